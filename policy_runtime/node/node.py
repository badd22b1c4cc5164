"""The runtime node: one zenoh session, its subscriptions, publishers, queryables and threads.

The robot's topics go through the configured wire (:meth:`RuntimeConfig.wire`), as one ROS node,
:data:`NODE_NAME` (on rmw_zenoh, what ``ros2 node list`` shows); the control plane is zenoh's
own, whatever the wire.

Start order makes the liveliness token mean "ready": planners are built (checkpoints loaded),
the encoder process holds their extractors and the control loop is ticking before
``navstudy/<robot>/runtime`` is declared. Close order is the reverse, ending with a zero Twist
and the session's close (an unclosed session keeps a process alive).

Every long-lived thread runs under one :class:`~policy_runtime.protocol.supervised.Supervisor`,
whose restart counts the status reports; closing stops the supervision first, so that a thread
that fails while the node shuts down is not started again.
"""

from __future__ import annotations

import logging

import zenoh

from policy_runtime import rosmsg
from policy_runtime.node.config import RuntimeConfig
from policy_runtime.node.control_plane import ControlPlane
from policy_runtime.node.encoders import EncoderThreads
from policy_runtime.node.link import ServiceWatch
from policy_runtime.node.loop import ControlLoop, Outputs
from policy_runtime.node.planners import PlannerEntry, build_planners
from policy_runtime.node.planners.base import Planner
from policy_runtime.node.sensors import SensorHub
from policy_runtime.protocol import Keys
from policy_runtime.protocol.supervised import Supervisor

log = logging.getLogger(__name__)

NODE_NAME = "navstudy_runtime"


class RuntimeNode:
    """A running policy runtime for robot ``robot_id``; use as a context manager or call close().

    ``extra_planners`` adds planner instances beside the configured ones (tests and embedders
    use it to host a planner the configuration cannot describe).
    """

    def __init__(
        self,
        robot_id: str,
        config: RuntimeConfig,
        zenoh_config: zenoh.Config,
        *,
        allow_untrained: bool = False,
        device: str = "cpu",
        torch_threads: int = 1,
        extra_planners: dict[str, Planner] | None = None,
    ) -> None:
        self.robot_id = robot_id
        self.config = config
        self.keys = Keys(robot_id)
        self.supervisor = Supervisor()
        self.session = zenoh.open(zenoh_config)
        self._closers: list = []
        try:
            self._start(allow_untrained, device, torch_threads, extra_planners or {})
        except BaseException:
            self.close()
            raise

    def _start(
        self, allow_untrained: bool, device: str, torch_threads: int, extra: dict[str, Planner]
    ) -> None:
        session, config, supervisor = self.session, self.config, self.supervisor
        self.ros = ros = config.wire().open(session, NODE_NAME)
        self._closers.append(ros.close)
        self.hub = SensorHub(ros, config, supervisor)
        self._closers.append(self.hub.close)
        self.planners: dict[str, PlannerEntry] = build_planners(
            config, self.hub, allow_untrained=allow_untrained, device=device
        )
        for name, planner in extra.items():
            self.planners[name] = PlannerEntry(name, planner.kind, planner)
        self.encoders = EncoderThreads(
            self.hub, self.planners, supervisor=supervisor, torch_threads=torch_threads
        )
        self._closers.append(self.encoders.close)
        cmd_vel = ros.publisher(config.topics.cmd_vel, rosmsg.TWIST)
        plan = ros.publisher(config.topics.plan, rosmsg.PATH)
        status, events = (
            session.declare_publisher(k) for k in (self.keys.status, self.keys.events)
        )
        self._closers.append(lambda: [p.undeclare() for p in (status, events)])
        self.service = ServiceWatch(session, supervisor)
        self._closers.append(self.service.close)
        self.loop = ControlLoop(
            robot_id=self.robot_id,
            config=config,
            hub=self.hub,
            planners=self.planners,
            outputs=Outputs(cmd_vel.put, plan.put, status.put, events.put),
            service=self.service,
            supervisor=supervisor,
            encode_rates=self.encoders.rates_hz,
        )
        loop = self.loop
        self.encoders.start(lambda: loop.active)
        self.loop.start()
        self._closers.append(self.loop.stop)
        self.control_plane = ControlPlane(session, self.keys, self.loop, self.service, supervisor)
        self.loop.malformed_sources.append(self.control_plane.malformed_counts)
        self._closers.append(self.control_plane.close)
        token = session.liveliness().declare_token(self.keys.runtime)
        self._closers.append(token.undeclare)
        log.info(
            "runtime %s up on %s: planners %s, control %.0f Hz",
            self.robot_id,
            ros.wire,
            ", ".join(self.planners),
            config.control_rate_hz,
        )

    def close(self) -> None:
        """Undeclare everything in reverse order and close the session (idempotent)."""
        self.supervisor.stop()
        while self._closers:
            closer = self._closers.pop()
            try:
                closer()
            except Exception:  # keep closing the rest: the session must be closed regardless
                log.exception("error while shutting the runtime down")
        if not self.session.is_closed():
            self.session.close()

    def __enter__(self) -> RuntimeNode:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
