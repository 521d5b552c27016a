"""The live view's core: who watches which topic, where it may listen, what was dropped."""
