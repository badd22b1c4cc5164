"""The simulator on the wire: a Jackal on any robot wire, plus the study's sim keys.

It speaks the robot wire it is given (:mod:`policy_runtime.wires`; zenoh-bridge-ros2dds by
default) exactly as a real robot on that wire does, as one ROS node (:data:`NODE_NAME`), so that
the runtime has one code path for both.

One thread steps the :class:`Simulation` on monotonic deadlines (fixed dt, scaled by the
real-time factor) and, between two steps, serves everything that changes the world: scenario
queries, trial events and the newest ``cmd_vel``. Doing that work in one thread keeps the world
free of locks and runs nothing inside zenoh's callbacks: every input arrives through a
``RingChannel``, which drops the oldest entry when the thread falls behind instead of blocking
zenoh's own thread (a dropped scenario query gets an empty reply at once). Sensors are published
from the same thread at their rates.

Malformed input of any kind (empty, too large, not JSON or CDR, deeply nested, of the wrong
shape) is counted, logged and dropped, and a scenario query gets an :class:`ErrorReply` naming
the field or the bound; sizes are checked before a payload's bytes are copied out of zenoh. The
stepping thread runs under a :class:`~policy_runtime.protocol.supervised.Supervisor`, so even a
bug that escapes all of that restarts the stepping instead of ending it.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass
from typing import Any

import zenoh

from policy_runtime import rosmsg
from policy_runtime.protocol import (
    MAX_PAYLOAD_BYTES,
    ErrorReply,
    Event,
    Keys,
    ProtocolError,
    ScenarioLoad,
    ScenarioReply,
    ScenarioRequest,
    TrialEnded,
    TrialStarted,
    decode,
)
from policy_runtime.protocol.supervised import Supervisor
from policy_runtime.protocol.zenoh_access import DATA_TOPICS
from policy_runtime.sim.metrics import TrialRecorder
from policy_runtime.sim.simulation import Simulation
from policy_runtime.wires import Wire, WireNode, wire

log = logging.getLogger(__name__)

CMD_TIMEOUT_S = 0.5
"""Simulated seconds without a cmd_vel after which the robot is commanded to stop."""

ODOM_EVERY = 1
LIDAR_EVERY = 5
CAMERA_EVERY = 5
CAMERA_PHASE = 2
"""At dt = 0.02 s: odom 50 Hz, LiDAR and camera 10 Hz, the camera two steps after the LiDAR so
that the two renderings never fall into the same step."""

MAX_LAG_S = 0.25
"""Further behind its deadlines than this, the loop restarts its clock instead of racing."""

NODE_NAME = "navstudy_sim"
LIDAR_FRAME = "velodyne"
CAMERA_FRAME = "camera"

CMD_RING = 16
EVENT_RING = 256
SCENARIO_RING = 32
"""Channel sizes: more than one step's worth of honest traffic, so only a flood loses entries."""


def _payload(payload: zenoh.ZBytes | None, limit: int, what: str) -> bytes:
    """The bytes of a payload of at most ``limit`` bytes, else ProtocolError (nothing copied)."""
    size = 0 if payload is None else len(payload)
    if payload is None or size == 0:
        raise ProtocolError(f"(body): {what} is required")
    if size > limit:
        raise ProtocolError(f"(body): {size} bytes, more than the {limit} allowed")
    return payload.to_bytes()


@dataclass(frozen=True)
class SimTopics:
    """The robot topics the simulator speaks (those of a Jackal, :data:`DATA_TOPICS`); the
    runtime's side of them is :class:`policy_runtime.node.config.Topics`."""

    lidar: str = DATA_TOPICS["lidar"]
    camera: str = DATA_TOPICS["image"]
    odom: str = DATA_TOPICS["odom"]
    cmd_vel: str = DATA_TOPICS["cmd_vel"]


class SimNode:
    """Publishes a :class:`Simulation`'s sensors and serves its control keys on a zenoh session.

    The caller owns the session and closes it after :meth:`close`.
    """

    def __init__(
        self,
        session: zenoh.Session,
        robot_id: str,
        sim: Simulation | None = None,
        *,
        ros: Wire | None = None,
        realtime_factor: float = 1.0,
    ) -> None:
        """``ros`` is the robot wire (with its namespace), zenoh-bridge-ros2dds when None."""
        if realtime_factor <= 0.0:
            raise ValueError(f"realtime_factor: must be > 0, got {realtime_factor}")
        self.session = session
        self.keys = Keys(robot_id)
        self.topics = SimTopics()
        self.wire = ros or wire()
        self.codec = self.wire.codec
        self.sim = sim or Simulation()
        self.realtime_factor = realtime_factor
        self.malformed = {"cmd_vel": 0, "events": 0, "scenario": 0}
        """Inputs dropped: undecodable Twists and events, refused scenario requests."""
        self.published = {"odom": 0, "lidar": 0, "camera": 0, "metrics": 0}
        self.overruns = 0
        self._cmd: tuple[float, float, float] | None = None
        self._recorder: TrialRecorder | None = None
        self._stop = threading.Event()
        self._supervisor = Supervisor()
        self.stopped = threading.Event()
        """Set when the stepping thread has ended, after :meth:`close` or because it failed."""
        self.failure: BaseException | None = None
        """What ended the stepping thread other than :meth:`close` (its supervisor restarts it
        after any Exception, so only e.g. SystemExit)."""
        self._thread: threading.Thread | None = None
        self._declared: list[Any] = []
        self._ros: WireNode | None = None

    # --- lifecycle ---------------------------------------------------------------------------

    def start(self) -> None:
        s, topics = self.session, self.topics
        self._ros = ros = self.wire.open(s, NODE_NAME)
        self._odom = ros.publisher(topics.odom, rosmsg.ODOMETRY)
        self._lidar = ros.publisher(topics.lidar, rosmsg.POINTCLOUD2)
        self._camera = ros.publisher(topics.camera, rosmsg.COMPRESSED_IMAGE)
        self._cmd_sub = ros.subscriber(
            topics.cmd_vel, rosmsg.TWIST, zenoh.handlers.RingChannel(CMD_RING)
        )
        self._metrics = s.declare_publisher(
            self.keys.sim_metrics, congestion_control=zenoh.CongestionControl.BLOCK
        )
        self._events = s.declare_subscriber(
            self.keys.events, zenoh.handlers.RingChannel(EVENT_RING)
        )
        self._scenario = s.declare_queryable(
            self.keys.sim_scenario, zenoh.handlers.RingChannel(SCENARIO_RING)
        )
        self._declared = [self._events, self._scenario, self._metrics]
        self._thread = threading.Thread(target=self._loop, name="sim-step", daemon=True)
        self._thread.start()
        log.info("simulator up: robot %s on %s", self.keys.robot_id, self.wire)

    def keys_of_topics(self) -> dict[str, str]:
        """The zenoh key of each robot topic on this simulator's wire."""
        types = {
            "lidar": rosmsg.POINTCLOUD2,
            "camera": rosmsg.COMPRESSED_IMAGE,
            "odom": rosmsg.ODOMETRY,
            "cmd_vel": rosmsg.TWIST,
        }
        return {
            name: self.wire.key(topic, types[name]) for name, topic in vars(self.topics).items()
        }

    def close(self) -> None:
        """Stop stepping and undeclare everything (the session itself stays open)."""
        self._supervisor.stop()
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        for entity in self._declared:
            entity.undeclare()
        self._declared = []
        if self._ros is not None:
            self._ros.close()
            self._ros = None

    # --- inputs ------------------------------------------------------------------------------

    def restarts(self) -> dict[str, int]:
        """How often the stepping thread was restarted after a failure (``sim-step``)."""
        return self._supervisor.restarts()

    def _read_commands(self) -> None:
        """Take every Twist that arrived since the last step; the newest valid one drives."""
        while (sample := self._cmd_sub.try_recv()) is not None:
            try:
                rosmsg.check_size(len(sample.payload), rosmsg.TWIST)
                v, omega = self.codec.decode_twist(sample.payload.to_bytes())
            except Exception as exc:  # rosmsg raises MessageDecodeError; anything else is a bug
                self.malformed["cmd_vel"] += 1
                count = self.malformed["cmd_vel"]
                if count == 1 or count % 100 == 0:
                    log.warning("malformed cmd_vel dropped (%d so far): %s", count, exc)
                continue
            self._cmd = (v, omega, time.monotonic())

    def _command(self) -> tuple[float, float]:
        cmd = self._cmd
        if cmd is None or time.monotonic() - cmd[2] > CMD_TIMEOUT_S / self.realtime_factor:
            return 0.0, 0.0
        return cmd[0], cmd[1]

    def _serve_scenarios(self) -> None:
        while (query := self._scenario.try_recv()) is not None:
            with query:  # dropping the query sends the final reply marker, whatever happens
                reply = self._handle_scenario(query.payload)
                try:
                    query.reply(query.key_expr, reply.to_bytes())
                except zenoh.ZError as exc:  # the asker went away
                    log.info("could not reply on %s: %s", query.key_expr, exc)

    def _handle_scenario(self, payload: zenoh.ZBytes | None) -> ScenarioReply | ErrorReply:
        """Load or reset the world; a trial being measured restarts its measurement from there.

        People start walking at once during a trial, otherwise when the next trial starts, so that
        an experimenter can load a scenario first and start the trial when ready.
        """
        try:
            raw = _payload(payload, MAX_PAYLOAD_BYTES, "a ScenarioLoad or ScenarioReset")
            request = decode(raw, ScenarioRequest)
            walking = self._recorder is not None
            if isinstance(request, ScenarioLoad):
                self.sim.load(request.scenario, request.approach, request.seed, walking=walking)
            else:
                self.sim.reset(walking=walking)
        except ValueError as exc:  # ProtocolError, or an approach the scenario does not have
            self.malformed["scenario"] += 1
            log.warning("scenario request refused: %s", exc)
            return ErrorReply(error=str(exc))
        except Exception as exc:  # a bug loading this request must not cost the next ones
            self.malformed["scenario"] += 1
            log.exception("scenario request failed")
            return ErrorReply(error=f"internal error: {type(exc).__name__}: {exc}")
        self._cmd = None  # the reset robot stands still until the next command arrives
        if self._recorder is not None:
            self._restart_recorder(self._recorder.trial_id, self._recorder.goal)
        scenario, approach, seed = self.sim.scenario or (None, None, None)
        log.info("world reset: scenario %s, approach %s, seed %s", scenario, approach, seed)
        return ScenarioReply(scenario=scenario, approach=approach, seed=seed)

    def _handle_events(self) -> None:
        while (sample := self._events.try_recv()) is not None:
            try:
                event = decode(_payload(sample.payload, MAX_PAYLOAD_BYTES, "an event"), Event)
            except ProtocolError as exc:
                self.malformed["events"] += 1
                log.warning("malformed event dropped: %s", exc)
                continue
            if isinstance(event, TrialStarted):
                self._restart_recorder(event.trial_id, (event.goal.x, event.goal.y))
                self.sim.start_walking()
                log.info("measuring trial %s towards %s", event.trial_id, event.goal)
            elif isinstance(event, TrialEnded):
                self._end_trial(event.trial_id)

    def _restart_recorder(self, trial_id: str, goal: tuple[float, float]) -> None:
        scenario, approach, _ = self.sim.scenario or (None, None, None)
        self._recorder = TrialRecorder(trial_id, goal, scenario, approach)
        self.sim.record(self._recorder)

    def _end_trial(self, trial_id: str) -> None:
        recorder = self._recorder
        if recorder is None or recorder.trial_id != trial_id:
            log.warning("trial %s ended but was not being measured; no metrics", trial_id)
            return
        self._recorder = None
        metrics = recorder.finish()
        self._metrics.put(metrics.to_bytes())
        self.published["metrics"] += 1
        log.info("trial %s metrics: %s", trial_id, metrics.model_dump_json())

    # --- stepping ----------------------------------------------------------------------------

    def _publish_sensors(self) -> None:
        sim, step = self.sim, self.sim.steps
        stamp = time.time()
        if step % ODOM_EVERY == 0:
            r = sim.robot
            self._odom.put(self.codec.encode_odometry(stamp, r.x, r.y, r.yaw, r.v, r.omega))
            self.published["odom"] += 1
        if step % LIDAR_EVERY == 0:
            self._lidar.put(self.codec.encode_pointcloud2(sim.lidar_points(), stamp, LIDAR_FRAME))
            self.published["lidar"] += 1
        if step % CAMERA_EVERY == CAMERA_PHASE:
            jpeg = sim.camera_jpeg()
            self._camera.put(self.codec.encode_compressed_image(jpeg, stamp, CAMERA_FRAME))
            self.published["camera"] += 1

    def _loop(self) -> None:
        try:
            self._supervisor.run("sim-step", self._step_until_stopped)
        except BaseException as exc:  # not restartable: make it visible, never hang silently
            self.failure = exc
            log.exception("simulation thread failed")
        finally:
            self.stopped.set()

    def _step_until_stopped(self) -> None:
        period = self.sim.dt / self.realtime_factor
        deadline = time.monotonic()
        while not self._stop.is_set():
            try:
                self._serve_scenarios()
                self._handle_events()
                self._read_commands()
            except zenoh.ZError as exc:
                log.error("zenoh error while serving control keys (continuing): %s", exc)
            self.sim.step(*self._command())
            if self._recorder is not None:
                self.sim.record(self._recorder)
            try:
                self._publish_sensors()
            except zenoh.ZError as exc:
                log.error("zenoh error while publishing (continuing): %s", exc)
            deadline += period
            delay = deadline - time.monotonic()
            if delay > 0.0:
                self._stop.wait(delay)
            elif delay < -MAX_LAG_S:
                self.overruns += 1
                deadline = time.monotonic()
