"""
dynamics_node's payload entities: ``payload/estimate``, ``~/payload/reset`` and their timer.

``PayloadPort`` is mixed into the node: ``_payload_build`` makes the
``logic.payload_supervisor.PayloadSupervisor`` (which decides everything),
``_payload_create`` the entities, ``_payload_apply`` takes the parameters;
the node hands over joint states (``_payload_measured``) and served
setpoints (``_payload.served``). The timer begins an update of the
estimate at ``payload.rate`` (``PAYLOAD_UPDATE_RATE`` when 0, nothing
published); the node runs its next stage after each command it serves
(``_payload_step``), so that no command waits for a whole update; what a
tick finds unfinished (no commands came) it finishes. An update ended
publishes the estimate.
"""

from geometry_msgs.msg import InertiaStamped
from msg_adapters import payload as adapt_payload
from std_srvs.srv import Trigger
from upspru_dynamics.core.payload import NONE
from upspru_dynamics.core.units import NS_PER_S
from upspru_dynamics.logic.payload_supervisor import declared_of, PayloadSupervisor
from upspru_dynamics.nodes.node_parameters import ParameterError

#: Updates of the payload's estimate per second when ``payload.rate`` is 0 (none published).
PAYLOAD_UPDATE_RATE = 10.0
#: The estimate's frame: the platform's, {P}.
PAYLOAD_FRAME = 'platform'


class PayloadPort:
    """The payload's part of dynamics_node (a mixin); see the module docstring."""

    def _payload_build(self, model, values):
        """Make the supervisor of ``model``'s payload (ParameterError: not a rigid body)."""
        try:
            self._payload = PayloadSupervisor(model, values)
        except ValueError as exc:
            raise ParameterError(str(exc)) from None
        self._payload_msg = InertiaStamped()
        self._payload_level = self._payload.level     # at the update begun
        self._estimate = False

    def _payload_create(self, values, publisher):
        """Create the service and the timer; ``publisher`` the node's payload/estimate."""
        self._payload_pub = publisher
        self.create_service(Trigger, '~/payload/reset', self._on_payload_reset)
        self._payload_timer = self.create_timer(self._payload_period(values) / NS_PER_S,
                                                self._on_payload_timer)

    @staticmethod
    def _payload_period(values):
        return round(NS_PER_S / (values['payload.rate'] or PAYLOAD_UPDATE_RATE))

    @staticmethod
    def _payload_problem(values, model):
        """Return why the declared payload is not a rigid body (a message), or None."""
        try:
            declared_of(values, NONE if model is None else model.payload)
        except ValueError as exc:
            return str(exc)
        return None

    def _payload_apply(self, values, model):
        """Take the ``payload.*`` parameters (a new ``model``: a new supervisor)."""
        self._payload_finish()                # its outcome published before anything changes
        if model is not self._payload.model:
            self._payload = PayloadSupervisor(model, values)
        self._payload.configure(values)
        self._estimate = values['payload.estimate']
        self._publish_estimate = values['payload.rate'] > 0
        period = self._payload_period(values)
        if self._payload_timer.timer_period_ns != period:
            self._payload_timer.timer_period_ns = period
            self._payload_timer.reset()

    def _payload_measured(self, stamp_ns, names, effort, position):
        """Hand a joint state's efforts and positions (by ``joint_names``) to the estimate."""
        joints = self._joint_names
        self._payload.measured(stamp_ns, adapt_payload.joint_column(names, effort, joints),
                               adapt_payload.joint_column(names, position, joints))

    def _on_payload_timer(self):
        """Begin an update of the estimate (one still unfinished ends first) and run a stage."""
        payload = self._payload
        if not self._active or payload.estimator is None:
            return
        self._payload_finish()
        self._payload_level = payload.level
        payload.begin_update()
        self._payload_step()

    def _payload_finish(self):
        """Finish an update still unfinished at once, and publish it."""
        if self._payload.finish_update():
            self._payload_updated()

    def _payload_step(self):
        """Run the next stage of the estimate's update (the node calls it after a command)."""
        if self._payload.advance():
            self._payload_updated()

    def _payload_updated(self):
        """Publish the estimate of an update ended (``payload.rate`` > 0); a change of level."""
        payload = self._payload
        found = payload.estimate_message_values()
        if self._publish_estimate and found is not None:
            self._payload_pub.publish(adapt_payload.fill_inertia(
                self._payload_msg, self.get_clock().now().to_msg(), PAYLOAD_FRAME, *found))
        if payload.level != self._payload_level:
            self.level_changed()

    def _on_payload_reset(self, request, response):
        """~/payload/reset: restart the estimate from the declared payload."""
        self._payload.reset()
        response.success = self._payload.estimator is not None
        response.message = ('estimate restarted from the declared payload' if response.success
                            else 'no estimate: payload.estimate is false')
        return response
