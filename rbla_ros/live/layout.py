"""What a Foxglove layout reads: the topics behind its panels (config/foxglove/rig_layout.json)."""

from __future__ import annotations

from collections.abc import Mapping
import json
from pathlib import Path
from typing import Any

#: The panel settings that name a topic (Raw Messages, the Diagnostics panels).
TOPIC_KEYS = ('topicPath', 'topicToRender')


def layout_topics(layout: Mapping[str, Any]) -> list[str]:
    """Every topic the layout's panels read, once each, in the order they come.

    A Plot or State Transitions path is ``/topic.field...``; the topic is what precedes its
    first dot.
    """
    topics: list[str] = []
    for config in layout['configById'].values():
        named = [p['value'].split('.')[0] for p in config.get('paths', [])]
        named += [config[k] for k in TOPIC_KEYS if config.get(k)]
        topics += [t for t in named if t not in topics]
    return topics


def read_layout(path: Path) -> dict[str, Any]:
    """A layout file as exported from Foxglove's Layouts menu."""
    return json.loads(path.read_text(encoding='utf-8'))  # type: ignore[no-any-return]
