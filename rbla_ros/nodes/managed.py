"""Managed (lifecycle) nodes: the plant emulator and the CAN bridge, the drivers of the rig.

:class:`ManagedNode` is rclpy's :class:`~rclpy.lifecycle.LifecycleNode` with what both drivers
need around it, so that each of them writes only its own four steps:

* ``configure()`` checks the parameters and opens the bus; ``activate()`` starts the loop and
  the frames; ``deactivate()`` brings the derailleur to idle and stops sending, the bus kept
  open; ``release()`` closes what configure opened (cleanup, shutdown and the error state).
* What configure creates through :meth:`ManagedNode.owned` (publishers, subscriptions,
  timers) is destroyed on release, so a reconfigure starts from nothing.
* A transition that raises goes to the error state: the reason is logged with its traceback
  (rclpy 7.1.6 logs nothing), kept, and reported on /diagnostics (``lifecycle_error``), and
  the node is cleaned up back to unconfigured.
* Parameters may change only while unconfigured: in any other state a set is refused as
  read-only, naming the state.  ``model`` stays read-only for the node's life.
* ``autostart`` (default true) walks configure and activate before the node spins, so
  ``ros2 run``, the demos and the runner see no difference; a refusal of configure raises
  the same :class:`~rbla_ros.errors.ConfigError` as an unmanaged node's start does.
"""

from __future__ import annotations

from collections.abc import Callable
import traceback
from typing import Any, TypeVar

from diagnostic_msgs.msg import DiagnosticStatus
from lifecycle_msgs.msg import State
from rcl_interfaces.msg import SetParametersResult
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter

from rbla_ros.errors import ConfigError

T = TypeVar('T')

SUCCESS, FAILURE, ERROR = (TransitionCallbackReturn.SUCCESS, TransitionCallbackReturn.FAILURE,
                           TransitionCallbackReturn.ERROR)
#: Lifecycle primary states by id, as ``~/get_state`` names them.
LABELS = {State.PRIMARY_STATE_UNCONFIGURED: 'unconfigured',
          State.PRIMARY_STATE_INACTIVE: 'inactive', State.PRIMARY_STATE_ACTIVE: 'active',
          State.PRIMARY_STATE_FINALIZED: 'finalized'}


class ManagedNode(LifecycleNode):
    """A lifecycle node whose subclass gives configure, activate, deactivate and release."""

    #: Parameters that stay read-only in every state (they decide the node's interface).
    fixed: tuple[str, ...] = ()

    def __init__(self, name: str, **kwargs: Any) -> None:
        super().__init__(name, **kwargs)
        #: True from activate's start (its publishers enabled) to deactivate's end; a
        #: subclass's deactivate may clear it earlier, under a lock of its own.
        self.active = False
        self.configured = False
        #: The last failed transition, '' while none failed since the last successful configure.
        self.lifecycle_error = ''
        self._error: BaseException | None = None
        self._owned: list[tuple[Callable[[Any], Any], Any]] = []

    # -- what a subclass gives ------------------------------------------------------------------

    def configure(self) -> None:
        """Check the parameters, open the bus, create the entities (through ``owned``)."""

    def activate(self) -> None:
        """Start the loop and the frames."""

    def deactivate(self) -> None:
        """Bring the derailleur to idle and stop sending; keep the bus open."""

    def release(self) -> None:
        """Close what configure opened (idempotent: it also runs after a failed configure)."""

    # -- helpers ---------------------------------------------------------------------------------

    def owned(self, entity: T, destroy: Callable[[Any], Any] | None = None) -> T:
        """``entity``, made in configure, destroyed on release (by ``destroy``, or by type)."""
        self._owned.append((destroy or self._destroyer(entity), entity))
        return entity

    def _destroyer(self, entity: Any) -> Callable[[Any], Any]:
        from rclpy.lifecycle import LifecyclePublisher
        from rclpy.publisher import Publisher
        from rclpy.subscription import Subscription
        from rclpy.timer import Timer

        if isinstance(entity, LifecyclePublisher):
            return self.destroy_lifecycle_publisher
        for kind, destroy in ((Publisher, self.destroy_publisher),
                              (Subscription, self.destroy_subscription),
                              (Timer, self.destroy_timer)):
            if isinstance(entity, kind):
                return destroy
        raise TypeError(f'cannot destroy a {type(entity).__name__}; give destroy=')

    @property
    def state_label(self) -> str:
        """The lifecycle state now: unconfigured, inactive, active or finalized."""
        state_id, label = self._state_machine.current_state
        return LABELS.get(state_id, str(label))

    def autostart(self) -> None:
        """With ``autostart``, configure and activate now; else wait for ``~/change_state``.

        Raises:
            ConfigError: if configure refused a parameter (as an unmanaged node's start).
            RuntimeError: if a transition failed for another reason.

        """
        if not self.get_parameter('autostart').value:
            self.get_logger().info('unconfigured: waiting for ~/change_state (autostart false)')
            return
        for name, trigger in (('configure', self.trigger_configure),
                              ('activate', self.trigger_activate)):
            if trigger() != SUCCESS:
                if isinstance(self._error, ConfigError):
                    raise self._error
                raise RuntimeError(f'{name} failed: {self.lifecycle_error}')

    def lock_parameters(self) -> None:
        """From now on, refuse parameter sets outside the unconfigured state."""
        self.add_on_set_parameters_callback(self._while_unconfigured)

    def _while_unconfigured(self, params: list[Parameter]) -> SetParametersResult:
        fixed = [p.name for p in params if p.name in self.fixed]
        if fixed:
            return SetParametersResult(successful=False,
                                       reason=f'{", ".join(fixed)} is read-only')
        state = self.state_label
        if state != 'unconfigured':
            return SetParametersResult(
                successful=False, reason=f'read-only while {state}: deactivate and clean up '
                '(lifecycle) first; configure then takes the new values')
        return SetParametersResult(successful=True)

    # -- the transitions -------------------------------------------------------------------------

    def _run(self, name: str, body: Callable[[], None]) -> TransitionCallbackReturn:
        try:
            body()
        except Exception as err:  # noqa: BLE001 - any failure of a transition is reported
            self._error = err
            self.lifecycle_error = f'{name} failed: {type(err).__name__}: {err}'
            self.get_logger().error(f'{self.lifecycle_error}\n{traceback.format_exc()}')
            return ERROR
        return SUCCESS

    def _release(self) -> None:
        self.active = False
        try:
            self.release()
        finally:
            owned, self._owned = self._owned, []
            for destroy, entity in reversed(owned):
                destroy(entity)
            self.configured = False

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Configure; the error state on any failure."""
        self._error, self.lifecycle_error = None, ''
        result = self._run('configure', self.configure)
        self.configured = result == SUCCESS
        return result

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Enable the lifecycle publishers, then start (what starts may publish at once)."""
        enabled = super().on_activate(state)
        if enabled != SUCCESS:
            return enabled
        self.active = True
        result = self._run('activate', self.activate)
        if result != SUCCESS:
            self.active = False
            super().on_deactivate(state)
        return result

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Idle and quiet, then disable the lifecycle publishers."""
        result = self._run('deactivate', self.deactivate)
        self.active = False
        return super().on_deactivate(state) if result == SUCCESS else result

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Back to unconfigured: everything configure made is gone."""
        return self._run('cleanup', self._release)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Finalized: idle and quiet if active, then released."""
        def body() -> None:
            if self.active:
                self.deactivate()
            self._release()
        return self._run('shutdown', body)

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """The error state: release what is open, report the reason, go back to unconfigured."""
        try:
            self._release()
        except Exception as err:  # noqa: BLE001 - the first failure is the one reported
            self.get_logger().error(f'clean-up after the error failed: {err}')
            return FAILURE  # -> finalized
        self.get_logger().error(f'in the error state ({self.lifecycle_error}); unconfigured now')
        self.report_now()
        return SUCCESS

    def lifecycle_values(self) -> dict[str, object]:
        """The lifecycle's /diagnostics values."""
        return {'lifecycle_state': self.state_label,
                'lifecycle_error': self.lifecycle_error or 'none'}

    def lifecycle_status(self) -> tuple[bytes, str, dict[str, object]]:
        """/diagnostics of a node that is not configured.

        ERROR with the reason after a failed transition, else OK and the state.
        """
        if self.lifecycle_error:
            return DiagnosticStatus.ERROR, self.lifecycle_error, self.lifecycle_values()
        return DiagnosticStatus.OK, f'{self.state_label} (lifecycle)', self.lifecycle_values()

    def report_now(self) -> None:
        """Publish /diagnostics now (the subclass's own report)."""

    def finish(self) -> None:
        """Before ``destroy_node``: shut down (on_shutdown) unless already finalized."""
        if self.state_label == 'finalized':
            return
        if not self.context.ok():  # a signal ended the spin: no transition can be published
            self._release()
            return
        try:
            self.trigger_shutdown()
        except Exception as err:  # noqa: BLE001 - the context may be gone (exit_when_finished)
            self.get_logger().warning(f'lifecycle shutdown: {err}; releasing directly')
            self._release()
