"""
The lifecycle (managed node) glue shared by dynamics_node and plant_node.

Both are ``rclpy.lifecycle.LifecycleNode``s with the standard services
(``~/change_state``, ``~/get_state``, ``~/get_available_states``,
``~/get_available_transitions``, ``~/get_transition_graph``).

- ``refuse_unavailable(node)``: a transition the current state does not
  offer is answered ``success: false`` and logged (rclpy 7.1.6 raises from
  the service callback instead, which would end the node).
- ``autostart(node)``: configure, then activate, at start-up (parameter
  ``autostart``); a failure raises ``ParameterError`` with the reason the
  node's ``configure_error`` holds (exit code 2, as a bad parameter).
- ``configure_failed(node, problem)``: a failed configure kept and logged.
- ``end_process_soon(node)``: after the shutdown transition the process
  ends (exit 0), once the service has answered.
- ``state_label(node)``: 'unconfigured', 'inactive', 'active', 'finalized', ...
- ``ServingTransitions``: the activate / deactivate transitions both nodes
  share (a base class before ``LifecycleNode``).
"""

import rclpy
from rclpy.lifecycle import TransitionCallbackReturn
from upspru_dynamics.nodes.node_parameters import ParameterError

SUCCESS = TransitionCallbackReturn.SUCCESS
FAILURE = TransitionCallbackReturn.FAILURE
#: [s] from the shutdown transition to the end of the process (the service answers first).
END_DELAY = 0.1


def state_label(node):
    """Return the node's lifecycle state label."""
    return node._state_machine.current_state[1]


def refuse_unavailable(node):
    """Answer a transition the current state does not offer with success false (logged)."""
    service = node._service_change_state
    take = service.callback

    def change_state(request, response):
        wanted = request.transition
        offered = [(tid, label) for tid, label, *_ in node._state_machine.available_transitions]
        if not any((label == wanted.label) if wanted.label else (tid == wanted.id)
                   for tid, label in offered):
            names = ', '.join(label for _, label in offered) or 'none'
            node.get_logger().warn(
                f'lifecycle transition {wanted.label or wanted.id!r} refused: not available '
                f"in state '{state_label(node)}' (available: {names})")
            response.success = False
            return response
        return take(request, response)

    service.callback = change_state


def autostart(node):
    """
    Configure and activate ``node``; ParameterError (its configure_error) on a failure.

    ``node.autostarting`` is true meanwhile: a failing configure leaves the
    logging to the FATAL line of ``run_node`` (one line).
    """
    node.autostarting = True
    try:
        configured = node.trigger_configure()
    finally:
        node.autostarting = False
    if configured != SUCCESS:
        raise ParameterError(getattr(node, 'configure_error', None) or 'configure failed')
    if node.trigger_activate() != SUCCESS:
        raise ParameterError('activate failed')


class ServingTransitions:
    """
    Activate serves, deactivate stops serving; each publishes the status at once.

    For a node with ``_active`` (read by its callbacks: an inactive node serves
    nothing and counts what arrives, ``setpoints_inactive`` /
    ``commands_inactive``) and ``_publish_diagnostics()``.
    """

    def on_activate(self, state):
        """Serve."""
        self._active = True
        self._publish_diagnostics()
        return SUCCESS

    def on_deactivate(self, state):
        """Stop serving: what arrives is counted, not served."""
        self._active = False
        self._publish_diagnostics()
        return SUCCESS


def configure_failed(node, problem):
    """
    Keep ``problem`` as the node's ``configure_error`` and log it; return FAILURE.

    Not logged while autostarting: ``run_node``'s FATAL line says it then.
    """
    node.configure_error = str(problem)
    if not node.autostarting:
        node.get_logger().error(f'configure failed: {problem}')
    return FAILURE


def end_process_soon(node):
    """Shut the node's context down in ``END_DELAY`` s: the spin ends, the process exits 0."""
    def end():
        timer.cancel()
        rclpy.try_shutdown(context=node.context)
    timer = node.create_timer(END_DELAY, end)


__all__ = ['autostart', 'configure_failed', 'end_process_soon', 'FAILURE', 'refuse_unavailable',
           'ServingTransitions', 'state_label', 'SUCCESS']
