"""
The plumbing dynamics_node and plant_node share: ``ManagedNode``, each node giving what differs.

Both are ``rclpy.lifecycle.LifecycleNode``s with the standard services
(``~/change_state``, ``~/get_state``, ``~/get_available_states``,
``~/get_available_transitions``, ``~/get_transition_graph``).
``ManagedNode`` gives each:

- its parameters: the node's ``TABLE`` (a ``param_table.Table``) declared
  at start (``node_parameters.declare``: a bad value raises
  ``ParameterError``, exit code 2); a run-time change validated as a whole
  (the table's rules, then the node's ``_check_change``), counted
  (``parameters_rejected``) when refused, and taken by the node's
  ``_apply``;
- the lifecycle: ``autostart`` configures and activates at start-up (a
  failure raises ``ParameterError`` with the reason, exit code 2);
  configure checks the parameters, builds what serves (``_build``, which
  may raise ``ParameterError``: FAILURE, logged, the node stays alive and
  unconfigured) and creates the topics (``_create``); every entity created
  then (publishers, subscriptions, timers, services: by set difference) is
  destroyed at cleanup and shutdown (then the process ends, exit 0);
  activate serves, deactivate stops (``_active``: an inactive node serves
  nothing and counts what arrives); a transition the current state does not
  offer is answered ``success: false`` and logged (rclpy 7.1.6 raises from
  the service callback instead, which would end the node);
- the status on ``/diagnostics``, built by the node's ``_status(level,
  texts)``: at ``diagnostics_rate`` (the timer follows a run-time change)
  and at once on a change of level (``level_changed``), at most
  ``status_rate.MAX_CHANGES_PER_SECOND`` a second, each carrying the worst
  level since the last one published, with its texts (``StatusGate``;
  ``_level()`` is the level now);
- the markers on the node's ``MARKERS_TOPIC``, at most ``markers.rate`` Hz
  (``markers_gate``), built only for a subscriber, of what ``_drawn()``
  says;
- the lean loop's subscriptions: ``realtime`` (a ``lean_spin.Realtime``),
  created in ``realtime_group()``.
"""

import time

from diagnostic_msgs.msg import DiagnosticArray
import msg_adapters as adapt
from msg_adapters import markers as adapt_markers
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from upspru_dynamics.core.geometry import joint_centres
from upspru_dynamics.core.units import NS_PER_S
from upspru_dynamics.logic.status_rate import RateGate, StatusGate
from upspru_dynamics.nodes import node_parameters as params
from upspru_dynamics.nodes.lean_spin import lean_group, Realtime
from upspru_dynamics.nodes.node_parameters import ParameterError
from visualization_msgs.msg import MarkerArray

SUCCESS = TransitionCallbackReturn.SUCCESS
FAILURE = TransitionCallbackReturn.FAILURE
#: [s] from the shutdown transition to the end of the process (the service answers first).
END_DELAY = 0.1
#: The kinds of entity a configure creates and a cleanup destroys (``destroy_<kind>``).
ENTITY_KINDS = ('publisher', 'subscription', 'timer', 'service')


class ManagedNode(LifecycleNode):
    """
    A lifecycle node with our parameters, entities, status and markers; see the module docstring.

    A subclass sets ``TABLE`` and ``MARKERS_TOPIC`` and gives ``_build``,
    ``_create``, ``_apply``, ``_level``, ``_status`` and ``_drawn``
    (``_check_change``, ``_release`` and ``_tick`` are optional).
    """

    TABLE = None
    MARKERS_TOPIC = None

    def __init__(self, name, lean=False, **kwargs):
        """
        Declare the parameters; with ``autostart``, configure and activate.

        ``lean``: the node's ``realtime`` subscriptions are served by
        ``LeanSpinner`` (created in its callback group) instead of an executor.
        """
        super().__init__(name, **kwargs)
        values = params.declare(self, self.TABLE)
        self.lean = lean
        self.realtime = Realtime()
        self.configure_error = None
        self.autostarting = False
        self.parameters_rejected = 0        # run-time changes refused
        self.markers_gate = RateGate()
        self._active = False
        self._configured = False
        self._inactive = 0                  # inputs taken while not active
        self._entities = []
        self._status_gate = StatusGate()
        self.add_pre_set_parameters_callback(self._count_refused)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._post_set_parameters)
        self._refuse_unavailable()
        if values['autostart']:
            self._autostart()

    def realtime_group(self):
        """Return the callback group of a real-time subscription (the lean loop's, or None)."""
        return lean_group() if self.lean else None

    def state_label(self):
        """Return the lifecycle state's label: 'unconfigured', 'inactive', 'active', ..."""
        return self._state_machine.current_state[1]

    # ------------------------------------------------------------------ lifecycle
    def on_configure(self, state):
        """Check the parameters, build what serves, create the topics."""
        values = params.values(self, self.TABLE)
        try:
            problem = self.TABLE.check_all(values)
            if problem:
                raise ParameterError(problem)
            self._build(values)
        except ParameterError as exc:
            self.configure_error = str(exc)
            if not self.autostarting:       # then run_node's FATAL line says it (one line)
                self.get_logger().error(f'configure failed: {exc}')
            return FAILURE
        self.configure_error = None
        before = self._entity_sets()
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._markers_pub = self.create_publisher(MarkerArray, self.MARKERS_TOPIC, 10)
        self._markers = adapt_markers.new_robot_markers(values['base_frame'])
        self._create(values)
        self._status_timer = self.create_timer(
            params.period_ns(values['diagnostics_rate']) / NS_PER_S, self._on_status_timer)
        self._entities = [(kind, entity) for kind, old, new in zip(
            ENTITY_KINDS, before, self._entity_sets()) for entity in new - old]
        self._configured = True
        self._apply(values)
        self._apply_markers(values)
        return SUCCESS

    def on_activate(self, state):
        """Serve."""
        self._active = True
        self.publish_status()
        return SUCCESS

    def on_deactivate(self, state):
        """Stop serving: what arrives is counted, not served."""
        self._active = False
        self.publish_status()
        return SUCCESS

    def on_cleanup(self, state):
        """Destroy the topics (back to unconfigured)."""
        self._destroy()
        return SUCCESS

    def on_shutdown(self, state):
        """Destroy the topics; the process then ends with exit code 0."""
        self._active = False
        if self._configured:
            self._destroy()

        def end():
            timer.cancel()
            rclpy.try_shutdown(context=self.context)
        timer = self.create_timer(END_DELAY, end)      # once the service has answered
        return SUCCESS

    def _entity_sets(self):
        return (set(self.publishers), set(self.subscriptions), set(self.timers),
                set(self.services))

    def _destroy(self):
        self._configured = False
        self.realtime.clear()
        for kind, entity in self._entities:
            getattr(self, f'destroy_{kind}')(entity)
        self._entities = []
        self._release()

    def _autostart(self):
        """Configure and activate; ParameterError (the configure's reason) on a failure."""
        self.autostarting = True
        try:
            configured = self.trigger_configure()
        finally:
            self.autostarting = False
        if configured != SUCCESS:
            raise ParameterError(self.configure_error or 'configure failed')
        if self.trigger_activate() != SUCCESS:
            raise ParameterError('activate failed')

    def _refuse_unavailable(self):
        """Answer a transition the current state does not offer with success false (logged)."""
        service = self._service_change_state
        take = service.callback

        def change_state(request, response):
            wanted = request.transition
            offered = [(tid, label)
                       for tid, label, *_ in self._state_machine.available_transitions]
            if not any((label == wanted.label) if wanted.label else (tid == wanted.id)
                       for tid, label in offered):
                names = ', '.join(label for _, label in offered) or 'none'
                self.get_logger().warn(
                    f'lifecycle transition {wanted.label or wanted.id!r} refused: not available '
                    f"in state '{self.state_label()}' (available: {names})")
                response.success = False
                return response
            return take(request, response)

        service.callback = change_state

    # ---------------------------------------------------------------- parameters
    def _problem(self, changes):
        """Return the first problem of a run-time change as a whole (a message), or None."""
        values = params.proposed(self, self.TABLE, changes)
        return self.TABLE.check_all(values) or self._check_change(values, changes)

    def _count_refused(self, changes):
        """Count a change the table refuses (here, or by rclpy's declared ranges)."""
        if self.TABLE.check_all(params.proposed(self, self.TABLE, changes)):
            self.parameters_rejected += 1
        return changes

    def _on_set_parameters(self, changes):
        """Validate a run-time change as a whole; nothing is applied here."""
        problem = self._problem(changes)
        if problem:
            self.get_logger().warn(f'parameter change rejected: {problem}')
            return SetParametersResult(successful=False, reason=problem)
        return SetParametersResult(successful=True)

    def _post_set_parameters(self, changes):
        if not self._configured:            # taken at configure
            return
        values = params.values(self, self.TABLE)
        self._apply(values)
        self._apply_markers(values)
        if any(change.name == 'diagnostics_rate' for change in changes):
            self._status_timer.timer_period_ns = params.period_ns(values['diagnostics_rate'])
            self._status_timer.reset()

    def _apply_markers(self, values):
        self.markers_gate.configure(values['markers.rate'])
        for marker in self._markers.markers:
            marker.header.frame_id = values['base_frame']

    def _check_change(self, values, changes):
        """Return the problem of a change the table allows (the node's own checks), or None."""
        return None

    def _release(self):
        """Let go of what ``_build`` made (at cleanup and shutdown)."""

    def _tick(self):
        """Do what is due before each periodic status (e.g. the stale check)."""

    # --------------------------------------------------------------- status, markers
    def level_changed(self, force=False):
        """Publish the status now (a change of level), at most a few times a second."""
        self.markers_gate.changed()
        level, texts = self._level()
        if self._status_gate.changed(time.monotonic(), level, texts) or force:
            self.publish_status()

    def publish_status(self):
        """Publish the status: the worst level since the last one, with its texts."""
        if not self._configured:
            return
        level, texts = self._status_gate.shown(*self._level())
        self._diagnostics_pub.publish(adapt.diagnostic_array(
            self.get_clock().now().to_msg(), [self._status(level, texts)]))

    def publish_markers(self):
        """Publish the robot markers of ``_drawn()``, if anybody listens."""
        if not self._configured or self._markers_pub.get_subscription_count() == 0:
            return                              # nobody looks: not even built
        drawn = self._drawn()
        if drawn is None:
            return                              # nothing drawable yet
        model, position, orientation, level, text = drawn
        try:
            b, A = joint_centres(model, position, orientation)
        except ValueError:                      # not a drawable pose
            return
        adapt_markers.fill_robot_markers(self._markers, b, A, orientation, level, text,
                                         self.get_clock().now().to_msg())
        self._markers_pub.publish(self._markers)

    def markers_due(self):
        """Publish the markers if they changed and their rate allows it now."""
        gate = self.markers_gate
        if gate.interval is not None and gate.take(time.monotonic()):
            self.publish_markers()

    def _on_status_timer(self):
        if self.markers_gate.take(time.monotonic()):       # the last change, if held
            self.publish_markers()
        self._tick()
        self.publish_status()


__all__ = ['END_DELAY', 'ENTITY_KINDS', 'FAILURE', 'ManagedNode', 'SUCCESS']
