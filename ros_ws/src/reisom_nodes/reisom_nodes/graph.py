"""Start a graph of reisom nodes, one process per node (``processes``) or all in this process on one executor
(``in_process``), watch it, and stop it cleanly: what ``ros2 launch`` would do, for ``reisom launch`` and
``reisom reconstruct``.

A graph is a list of ``NodeSpec`` (a node kind from ``NODE_KINDS``, its name and parameters); a YAML graph file
has ``mode``, optional ``domain_id`` and ``nodes: [{kind, name, parameters}]``.
"""

from __future__ import annotations

import ctypes
import importlib
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import yaml

from reisom_core.errors import ConfigError, ReisomError

from reisom_nodes.node_base import LOOPBACK_ENV, ensure_loopback

GraphMode = Literal["processes", "in_process"]

# kind -> (module, class). Each module also has main() (console script / ``python -m``).
NODE_KINDS: dict[str, tuple[str, str]] = {
    "player": ("reisom_nodes.player", "PlayerNode"),
    "recorder": ("reisom_nodes.recorder", "RecorderNode"),
    "optimizer": ("reisom_nodes.optimizer_node", "OptimizerNode"),
    "mask": ("reisom_nodes.mask_node", "MaskNode"),
    "scene": ("reisom_nodes.scene_node", "SceneNode"),
    "object_model": ("reisom_nodes.object_model_node", "ObjectModelNode"),
    "object_pose": ("reisom_nodes.object_pose_node", "ObjectPoseNode"),
    "hand": ("reisom_nodes.hand_node", "HandNode"),
}


class GraphError(ReisomError):
    """A node of a running graph died or failed; the message names it."""


@dataclass
class NodeSpec:
    kind: str
    name: str = ""
    parameters: dict[str, Any] = field(default_factory=dict)
    remap: dict[str, str] = field(default_factory=dict)  # topic -> the name it has on this graph (ROS remapping)
    nice: int = 0  # processes mode: the node's process runs this much nicer than the launcher (0..19; on 2 cores
    # the live graph lets the hand stage, which every hand state comes from, take the cores first)

    def __post_init__(self) -> None:
        if self.kind not in NODE_KINDS:
            raise ConfigError(f"unknown node kind {self.kind!r}; kinds: {', '.join(NODE_KINDS)}")
        if not isinstance(self.nice, int) or isinstance(self.nice, bool) or not 0 <= self.nice <= 19:
            raise ConfigError(f"node {self.kind}: nice must be an integer 0..19, got {self.nice!r}")
        if not self.name:
            self.name = f"reisom_{self.kind}"

    @property
    def module(self) -> str:
        return NODE_KINDS[self.kind][0]

    def node_class(self) -> type:
        module, cls = NODE_KINDS[self.kind]
        return getattr(importlib.import_module(module), cls)


def load_graph_file(path: str | Path) -> tuple[list[NodeSpec], GraphMode | None, int | None]:
    """Read a YAML graph description: ``mode``, ``domain_id`` and ``nodes``."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"graph file not found: {p}")
    try:
        data = yaml.safe_load(p.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ConfigError(f"{p}: not valid YAML: {exc}") from exc
    if not isinstance(data, dict) or not isinstance(data.get("nodes"), list) or not data["nodes"]:
        raise ConfigError(f"{p}: expected a mapping with a non-empty 'nodes' list")
    unknown = set(data) - {"mode", "domain_id", "nodes", "remap", "camera"}
    if unknown:
        raise ConfigError(f"{p}: unknown key(s) {sorted(unknown)}; valid: mode, domain_id, nodes, remap, camera")
    shared = dict(camera_remaps(data["camera"], str(p)) if data.get("camera") else {})
    shared.update(_remaps(data.get("remap"), f"{p}: remap"))
    specs = []
    for i, item in enumerate(data["nodes"]):
        if not isinstance(item, dict) or "kind" not in item:
            raise ConfigError(f"{p}: nodes[{i}] needs a 'kind' ({', '.join(NODE_KINDS)})")
        extra = set(item) - {"kind", "name", "parameters", "remap", "nice"}
        if extra:
            raise ConfigError(f"{p}: nodes[{i}]: unknown key(s) {sorted(extra)}; valid: kind, name, parameters, "
                              "remap, nice")
        params = item.get("parameters") or {}
        if not isinstance(params, dict):
            raise ConfigError(f"{p}: nodes[{i}].parameters must be a mapping")
        remap = {**shared, **_remaps(item.get("remap"), f"{p}: nodes[{i}].remap")}
        try:
            specs.append(NodeSpec(str(item["kind"]), str(item.get("name") or ""), dict(params), remap,
                                  item.get("nice", 0)))
        except ConfigError as exc:
            raise ConfigError(f"{p}: nodes[{i}]: {exc}") from None
    names = [s.name for s in specs]
    if len(set(names)) != len(names):
        raise ConfigError(f"{p}: node names must be unique, got {names}")
    mode = data.get("mode")
    if mode not in (None, "processes", "in_process"):
        raise ConfigError(f"{p}: mode must be 'processes' or 'in_process', got {mode!r}")
    domain = data.get("domain_id")
    if domain is not None and (not isinstance(domain, int) or not 0 <= domain <= 232):
        raise ConfigError(f"{p}: domain_id must be an integer 0..232")
    return specs, mode, domain


def _remaps(value: Any, where: str) -> dict[str, str]:
    if value is None:
        return {}
    if not isinstance(value, dict) or not all(isinstance(k, str) and isinstance(v, str) and k.startswith("/")
                                              and v.startswith("/") for k, v in value.items()):
        raise ConfigError(f"{where} must map absolute topic names to absolute topic names (/from: /to)")
    return dict(value)


def camera_remaps(layout: str, where: str = "camera") -> dict[str, str]:
    """The remapping of reisom's camera topics onto a driver's layout (``reisom_core.topics.CAMERA_LAYOUTS``)."""
    from reisom_core import topics as T

    if layout not in T.CAMERA_LAYOUTS:
        raise ConfigError(f"{where}: unknown camera layout {layout!r}; known: {', '.join(T.CAMERA_LAYOUTS)} "
                          "(or remap the topics one by one)")
    return {k: v for k, v in T.CAMERA_LAYOUTS[layout].items() if k != v}


_INIT_LOCK = threading.Lock()
DISCOVERY_OFF = "OFF"


def _init_context(context: Any, domain_id: int | None, private: bool) -> None:
    """``rclpy.init`` of one Context; ``private``: with automatic discovery OFF for this Context only.

    rcl reads ROS_AUTOMATIC_DISCOVERY_RANGE when a Context is initialized and its participant keeps it: with OFF
    the participant announces itself to nobody and listens to nobody, while the endpoints inside it (every node
    of an in-process run) still match each other. That isolates one run from every other participant, of this
    process (a stale graph of an earlier run, a test's node) or of any other (a ROS tool or a stale node on the
    same domain), per run. (Fast DDS partitions, the token of process-mode runs, are fixed per process.) The
    variable is changed only around the call, under a lock, so no other Context or child process sees OFF."""
    import rclpy

    kwargs = {} if domain_id is None else {"domain_id": domain_id}
    if not private:
        rclpy.init(context=context, **kwargs)
        return
    with _INIT_LOCK:
        saved = os.environ.get(LOOPBACK_ENV)
        os.environ[LOOPBACK_ENV] = DISCOVERY_OFF
        try:
            rclpy.init(context=context, **kwargs)
        finally:
            if saved is None:
                os.environ.pop(LOOPBACK_ENV, None)
            else:
                os.environ[LOOPBACK_ENV] = saved


_PR_SET_PDEATHSIG = 1


def die_with_parent(parent_pid: int, sig: int = signal.SIGKILL) -> Any:
    """A ``preexec_fn``: the child gets ``sig`` (default SIGKILL) when the process that started it dies
    (PR_SET_PDEATHSIG), so no node outlives ``reisom launch``/``reconstruct``, even when that one is SIGKILLed."""

    try:  # resolved here, in the parent: the child runs only the call (no dlopen between fork and exec)
        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):  # not Linux: the process-group stop in Graph.stop still applies
        return None

    def setup() -> None:
        prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0)
        if os.getppid() != parent_pid:  # the parent died before prctl took effect
            os._exit(1)

    return setup


def _niced(setup: Any, nice: int) -> Any:
    """A ``preexec_fn``: ``setup`` (None: nothing), then the child ``nice`` steps nicer (0: ``setup`` itself).

    Each node runs in a session of its own (its process group: the stop), and with the kernel's autogroup
    scheduling CPU time is shared between sessions before nice values count, so the child's session's autogroup
    nice is set too (``/proc/self/autogroup``; where there are none, the process nice is all there is). Without it a
    nicer node took as much CPU as the hand stage it was meant to yield to (measured: 50/50 instead of 26/74)."""
    if not nice:
        return setup
    from reisom_core.live.run_worker import set_autogroup_nice

    def niced() -> None:
        if setup is not None:
            setup()
        set_autogroup_nice(nice)  # a failure leaves the process nice only (this child cannot log it)
        os.nice(nice)

    return niced


class Terminated(BaseException):
    """SIGTERM arrived: unwinds like KeyboardInterrupt (every ``finally`` runs), then exits 143."""

    def __init__(self, signum: int = signal.SIGTERM) -> None:
        super().__init__(f"terminated by {signal.Signals(signum).name}")
        self.signum = signum


def raise_on_sigterm() -> None:
    """In the main thread: SIGTERM (what systemd, docker and supervisors send) raises ``Terminated`` so a run
    stops as Ctrl-C stops it: nodes stopped, staging directory removed, a message, exit 143."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        return

    def handler(signum: int, frame: Any) -> None:
        raise Terminated(signum)

    signal.signal(signal.SIGTERM, handler)


class _NoAliasDumper(yaml.SafeDumper):
    """Writes a value shared by two parameters twice: rcl's params-file parser refuses YAML aliases."""

    def ignore_aliases(self, data: Any) -> bool:
        return True


def _ros_param_value(v: Any) -> Any:
    return list(v) if isinstance(v, tuple) else v


class Graph:
    """A running set of nodes. ``start()``, then ``check()`` regularly (raises GraphError when a node died or
    failed), ``done(name)`` to ask whether a node finished its job, and ``stop()`` (always, in a finally)."""

    def __init__(self, specs: list[NodeSpec], mode: GraphMode = "processes", domain_id: int | None = None,
                 log_dir: str | Path | None = None, scope: Any = None, private: bool = False) -> None:
        self.specs = list(specs)
        self.mode: GraphMode = mode
        # private (in_process): every node of the run lives in this graph's one Context, whose DDS participant
        # then does no discovery at all (see _init_context): nothing outside this run can exchange a message
        # with it, whatever DDS profile this process loaded before
        self.private = bool(private) and mode == "in_process"
        self.scope = scope  # a run_scope.RunScope: its domain, partition profile and lock go to every process
        self.domain_id = scope.domain_id if scope is not None else domain_id
        self._tmp = tempfile.TemporaryDirectory(prefix="reisom_graph_")
        self.log_dir = Path(log_dir) if log_dir else Path(self._tmp.name)
        self.procs: dict[str, subprocess.Popen] = {}
        self.nodes: dict[str, Any] = {}
        self.context = None
        self.executor = None
        self._spin_thread: threading.Thread | None = None
        self._finished: set[str] = set()
        self._logs: dict[str, Path] = {}

    # --- environment ----------------------------------------------------------------------------------------
    def child_env(self) -> dict[str, str]:
        with _INIT_LOCK:  # not while a private Context is being initialized (see _init_context)
            env = dict(os.environ)
        if not env.get(LOOPBACK_ENV):
            env[LOOPBACK_ENV] = "LOCALHOST"
        if self.domain_id is not None:
            env["ROS_DOMAIN_ID"] = str(self.domain_id)
        if self.scope is not None:
            env.update(self.scope.env())
        env.setdefault("PYTHONUNBUFFERED", "1")
        return env

    # --- start / stop ---------------------------------------------------------------------------------------
    def start(self, specs: list[NodeSpec] | None = None) -> None:
        """Start ``specs`` (default: all of the graph's); may be called again to add nodes (e.g. the player)."""
        specs = self.specs if specs is None else specs
        if self.mode == "processes":
            for spec in specs:
                self._start_process(spec)
        else:
            remapped = [s.name for s in specs if s.remap]
            if remapped:
                raise GraphError(f"topic remapping needs one process per node (mode: processes); "
                                 f"{', '.join(remapped)} remap topics")
            self._ensure_context()
            for spec in specs:
                try:
                    node = spec.node_class()(context=self.context, parameters=spec.parameters, node_name=spec.name)
                except ReisomError as exc:
                    raise GraphError(f"node {spec.name} could not start: {exc}") from exc
                except Exception as exc:
                    raise GraphError(f"node {spec.name} could not start: {type(exc).__name__}: {exc}") from exc
                self.nodes[spec.name] = node
                self.executor.add_node(node)
        for spec in specs:
            if spec not in self.specs:
                self.specs.append(spec)

    def _ensure_context(self) -> None:
        if self.context is not None:
            return
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        ensure_loopback()
        self.context = Context()
        _init_context(self.context, self.domain_id, self.private)
        self.executor = SingleThreadedExecutor(context=self.context)
        self._spin_thread = threading.Thread(target=self._spin, name="reisom_graph_executor", daemon=True)
        self._spin_thread.start()

    def _spin(self) -> None:
        from rclpy.executors import ExternalShutdownException

        try:
            self.executor.spin()
        except (ExternalShutdownException, KeyboardInterrupt):
            pass

    def _start_process(self, spec: NodeSpec) -> None:
        params_file = Path(self._tmp.name) / f"{spec.name}.params.yaml"
        params = {k: _ros_param_value(v) for k, v in spec.parameters.items()}
        params_file.write_text(yaml.dump({spec.name: {"ros__parameters": params}}, Dumper=_NoAliasDumper,
                                         sort_keys=True))
        log_path = self.log_dir / f"{spec.name}.log"
        self.log_dir.mkdir(parents=True, exist_ok=True)
        log = open(log_path, "wb")
        cmd = [sys.executable, "-m", spec.module, "--ros-args", "-r", f"__node:={spec.name}",
               "--params-file", str(params_file)]
        for src, dst in sorted(spec.remap.items()):
            cmd += ["-r", f"{src}:={dst}"]
        self.procs[spec.name] = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                                 env=self.child_env(), start_new_session=True,
                                                 pass_fds=self.scope.pass_fds if self.scope is not None else (),
                                                 preexec_fn=_niced(die_with_parent(os.getpid()), spec.nice))
        log.close()
        self._logs[spec.name] = log_path

    def log_tail(self, name: str, lines: int = 15) -> str:
        path = self._logs.get(name)
        if path is None or not path.is_file():
            return ""
        text = path.read_text(errors="replace").strip().splitlines()
        return "\n".join(text[-lines:])

    # --- watching -------------------------------------------------------------------------------------------
    def check(self) -> None:
        """Raise GraphError naming the first node that died or failed."""
        if self.mode == "processes":
            for name, proc in self.procs.items():
                rc = proc.poll()
                if rc is None:
                    continue
                if rc == 0:
                    self._finished.add(name)
                    continue
                tail = self.log_tail(name)
                raise GraphError(f"node {name} exited with code {rc}" + (f"; its last output:\n{tail}" if tail else ""))
        else:
            for name, node in self.nodes.items():
                if node.fatal_error:
                    raise GraphError(node.fatal_error)
                if node.done.is_set():
                    self._finished.add(name)
            if self._spin_thread is not None and not self._spin_thread.is_alive() and self.context.ok():
                raise GraphError("the graph's executor stopped unexpectedly")

    def done(self, name: str) -> bool:
        self.check()
        return name in self._finished

    def alive(self, name: str) -> bool:
        if self.mode == "processes":
            proc = self.procs.get(name)
            return proc is not None and proc.poll() is None
        node = self.nodes.get(name)
        return node is not None and not node.done.is_set() and node.fatal_error is None

    def stop(self, timeout_s: float = 5.0) -> None:
        """Stop every node: SIGINT (Ctrl-C) to each process group, then SIGTERM/SIGKILL after ``timeout_s``."""
        for name, proc in self.procs.items():
            if proc.poll() is None:
                try:
                    os.killpg(proc.pid, signal.SIGINT)
                except ProcessLookupError:
                    pass
        deadline = time.monotonic() + timeout_s
        for proc in self.procs.values():
            remaining = max(0.1, deadline - time.monotonic())
            try:
                proc.wait(timeout=remaining)
            except subprocess.TimeoutExpired:
                try:
                    os.killpg(proc.pid, signal.SIGTERM)
                    proc.wait(timeout=2.0)
                except (ProcessLookupError, subprocess.TimeoutExpired):
                    try:
                        os.killpg(proc.pid, signal.SIGKILL)
                    except ProcessLookupError:
                        pass
                    proc.wait()
        if self.context is not None:
            for node in self.nodes.values():
                stop = getattr(node, "stop", None)
                if stop is not None:
                    stop()
            self.executor.shutdown(timeout_sec=timeout_s)
            if self._spin_thread is not None:
                self._spin_thread.join(timeout=timeout_s)
            for node in self.nodes.values():
                try:
                    node.destroy_node()
                except Exception:  # already destroyed with the context
                    pass
            self.context.try_shutdown()
            self.context = None
        self._tmp.cleanup()

    def __enter__(self) -> "Graph":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.stop()


def run_graph(specs: list[NodeSpec], mode: GraphMode = "processes", domain_id: int | None = None) -> int:
    """Run a graph until Ctrl-C / SIGTERM or until every node has ended; 0 when all ended cleanly (also after
    Ctrl-C or SIGTERM: every node was stopped)."""
    raise_on_sigterm()
    graph = Graph(specs, mode, domain_id)
    try:
        graph.start()
        print(f"reisom launch: {len(specs)} node(s) running ({mode}; ROS_DOMAIN_ID="
              f"{domain_id if domain_id is not None else os.environ.get('ROS_DOMAIN_ID', '0')}); Ctrl-C stops",
              flush=True)
        while True:
            graph.check()
            if all(graph.done(s.name) for s in specs):
                return 0
            time.sleep(0.2)
    except (KeyboardInterrupt, Terminated) as exc:
        why = "Ctrl-C" if isinstance(exc, KeyboardInterrupt) else str(exc)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)  # a second SIGTERM must not cut the stop short
        print(f"reisom launch: {why}: stopping {len(graph.specs)} node(s)", flush=True)
        graph.stop()
        print("reisom launch: every node stopped", flush=True)
        return 0
    finally:
        graph.stop()
