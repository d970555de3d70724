"""The experiment configuration: one TOML file, one table per parameter dataclass.

Defaults, then the file, then command-line ``section.key=value`` overrides (nested tables by
their dotted path: ``sensors.gps.rate_hz=5``). ``validate`` refuses up front everything an
episode would refuse, naming the key, so a bad config fails before any file is written.
"""

from __future__ import annotations

import hashlib
import json
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from ua_sumo.config import ConfigError, from_mapping, load_toml, to_mapping
from ua_sumo.datasets.car_following import CarFollowingParams
from ua_sumo.detect.config import DetectorConfig
from ua_sumo.faults.config import FaultConfig
from ua_sumo.mitigate.config import MitigationConfig
from ua_sumo.sensors.suite import SensorParams
from ua_sumo.sim.episode import EpisodeParams
from ua_sumo.sim.stop_sign import StopSignScenarioParams
from ua_sumo.sim.sumo_world import SumoParams
from ua_sumo.sim.traffic import TrafficParams


@dataclass(frozen=True, slots=True)
class RunParams:
    """The Monte Carlo run as a whole."""

    name: str = "default"
    """Experiment name (the default output folder is ``outputs/<name>``)."""
    seed: int = 20261214
    """Experiment seed (>= 0); episode i's seeds are the i-th child of its SeedSequence."""
    episodes: int = 4
    """Number of episodes."""
    workers: int = 0
    """Worker processes (0: one per available core)."""
    record: tuple[int, ...] = (0,)
    """Indices of the episodes recorded to Rerun ``.rrd`` files."""
    spawn_viewer: bool = False
    """Open the Rerun viewer on each recording (only where a display exists)."""
    kind: Literal["sumo", "car_following"] = "sumo"
    """``sumo``: episodes in SUMO traffic (``ua_sumo.sim.episode``); ``car_following``: the
    longitudinal set of section 2.2 without SUMO (``[car_following]``; ``record`` is ignored)."""
    trials_per_driver: int = 0
    """Trials that share one simulated driver: episode i is driven by driver i // n of the
    population (``episode.driver_population_seed``) and the trace gains ``trial_id``,
    ``driver_id`` and ``road`` (0: every episode as ``[episode]`` says, no split columns)."""
    roads: tuple[str, ...] = ()
    """Roads in rotation: episode i drives ``roads[i % len(roads)]`` (empty: ``episode.road``)."""
    driver_style: Literal["any", "smooth", "frequent"] = "any"
    """With ``trials_per_driver``: driver k is the k-th population driver of this pedal style
    (Fig. 2.11; ``frequent`` for the false-alarm set of Fig. 2.20)."""
    executor: Literal["auto", "serial", "pool", "ray"] = "auto"
    """Who runs the episodes: ``serial`` in this process, ``pool`` local worker processes,
    ``ray`` a Ray cluster (``ray_address``); ``auto``: serial for one worker, else the pool."""
    ray_address: str = "auto"
    """With ``executor = "ray"``: ``auto`` joins the running cluster or starts a local one,
    ``local`` always starts a local instance, else the cluster's address (``host:port`` or
    ``ray://host:port``)."""
    worker_max_episodes: int = 50
    """A pool worker process is replaced after this many episodes (bounds what leaks)."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "roads", tuple(self.roads))
        object.__setattr__(self, "record", tuple(self.record))
        if self.seed < 0:
            raise ValueError(f"experiment.seed must be >= 0, got {self.seed}")
        if self.trials_per_driver < 0:
            raise ValueError(
                f"experiment.trials_per_driver must be >= 0, got {self.trials_per_driver}"
            )
        if self.driver_style != "any" and self.trials_per_driver == 0:
            raise ValueError("experiment.driver_style needs experiment.trials_per_driver >= 1")
        from ua_sumo.road import ROAD_NAMES

        for road in self.roads:
            if road not in ROAD_NAMES:
                raise ValueError(
                    f"unknown road {road!r} in experiment.roads; known: {', '.join(ROAD_NAMES)}"
                )
        if self.episodes < 1:
            raise ValueError(f"experiment.episodes must be >= 1, got {self.episodes}")
        if self.workers < 0:
            raise ValueError(f"experiment.workers must be >= 0, got {self.workers}")
        if self.worker_max_episodes < 1:
            raise ValueError("experiment.worker_max_episodes must be >= 1")
        if not self.name or "/" in self.name or self.name.startswith("."):
            raise ValueError(f"experiment.name must be a plain name, got {self.name!r}")
        bad = [i for i in self.record if not 0 <= i < self.episodes]
        if bad:
            raise ValueError(
                f"experiment.record names episode {bad[0]}, but the run has episodes "
                f"0..{self.episodes - 1}"
            )
        if not self.ray_address:
            raise ValueError("experiment.ray_address must not be empty (auto, local or host:port)")


FINGERPRINT_EXCLUDED = (
    "experiment.name",
    "experiment.episodes",
    "experiment.workers",
    "experiment.record",
    "experiment.spawn_viewer",
    "experiment.executor",
    "experiment.ray_address",
    "experiment.worker_max_episodes",
)
"""Keys that change no episode's trace: who runs it, how many there are, which are recorded.
Everything else of the resolved config is in the fingerprint, so a new table or key can never
be left out of it by mistake."""


@dataclass(frozen=True, slots=True)
class ExperimentConfig:
    """A whole experiment: one TOML file, one table per section."""

    experiment: RunParams = field(default_factory=RunParams)
    episode: EpisodeParams = field(default_factory=EpisodeParams)
    traffic: TrafficParams = field(default_factory=TrafficParams)
    sumo: SumoParams = field(default_factory=SumoParams)
    faults: FaultConfig = field(default_factory=FaultConfig)
    sensors: SensorParams = field(default_factory=SensorParams)
    detector: DetectorConfig = field(default_factory=DetectorConfig)
    mitigation: MitigationConfig = field(default_factory=MitigationConfig)
    stop_sign: StopSignScenarioParams = field(default_factory=StopSignScenarioParams)
    """Episodes on the ``stop_sign`` road (section 2.5.2, Fig. 2.22): where the ego starts,
    the crossing traffic, the stop behaviour; its ``duration_s`` and ``plant`` are the
    episode's."""
    car_following: CarFollowingParams = field(default_factory=CarFollowingParams)

    def episode_seeds(self) -> list:
        """Every episode's seeds (for small runs and tests; ``plan.seeds_of`` is O(1))."""
        from ua_sumo.sim.episode import EpisodeSeeds

        return [
            EpisodeSeeds.of_episode(self.experiment.seed, i)
            for i in range(self.experiment.episodes)
        ]

    def trace_config(self) -> dict:
        """The resolved config without ``FINGERPRINT_EXCLUDED``: what a trace depends on."""
        data = to_mapping(self)
        for dotted in FINGERPRINT_EXCLUDED:
            section, key = dotted.split(".")
            data[section].pop(key)
        # The weights the detectors load are as much a part of the run as the config.
        if digest := self.detector.weights_digest():
            data["detector"]["weights_digest"] = digest
        return data

    def fingerprint(self) -> str:
        """Hash of the whole resolved config except ``FINGERPRINT_EXCLUDED``."""
        text = json.dumps(self.trace_config(), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def embedded_default() -> ExperimentConfig:
    """The configuration ``python -m ua_sumo.experiment`` runs with no file: the class
    defaults, with UA injected in random 3-s blocks (section 2.3.3) and the shipped
    data-driven detector online, so that a new user sees the whole chain. A config file is
    read over the plain class defaults (no fault, no detector unless it says so)."""
    return ExperimentConfig(
        faults=FaultConfig(kind="ua_blocks"), detector=DetectorConfig(("sequential",))
    )


def config_differences(a: dict, b: dict, prefix: str = "") -> list[str]:
    """Dotted keys whose values differ between two config mappings."""
    out = []
    for key in sorted(set(a) | set(b)):
        va, vb = a.get(key), b.get(key)
        name = f"{prefix}.{key}" if prefix else key
        if isinstance(va, dict) and isinstance(vb, dict):
            out += config_differences(va, vb, name)
        elif va != vb:
            out.append(name)
    return out


def _set_path(data: dict, dotted: str, raw: str) -> None:
    """Apply a ``--set a.b.c=value`` override; the value is parsed as TOML (a bare word is a
    string)."""
    parts = [p.strip() for p in dotted.split(".")]
    if len(parts) < 2 or not all(parts):
        raise ConfigError(f"--set expects section.key=value (tables by dots), got {dotted!r}")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    node = data
    for part in parts[:-1]:
        child = node.setdefault(part, {})
        if not isinstance(child, dict):
            raise ConfigError(f"--set {dotted}: {part!r} is a value, not a table")
        node = child
    node[parts[-1]] = value


def resolve_config(path: Path | None, overrides: Sequence[str] = ()) -> ExperimentConfig:
    """Defaults, then the TOML file, then command-line ``a.b.c=value`` overrides; validated."""
    if path is not None:
        base = load_toml(ExperimentConfig, path)  # validates the file on its own first
    else:
        base = embedded_default()
    data = to_mapping(base)
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"--set expects section.key=value, got {item!r}")
        key, raw = item.split("=", 1)
        _set_path(data, key.strip(), raw.strip())
    config = from_mapping(ExperimentConfig, data)
    validate(config)
    return config


def validate(config: ExperimentConfig) -> None:
    """Refuse, before anything runs, what the episodes would refuse (``ConfigError`` naming
    the key): roads without a network or without a circuit, durations that are no whole
    number of steps, drivers the population cannot give."""
    from ua_sumo.experiment.plan import episode_for
    from ua_sumo.faults.config import build_fault
    from ua_sumo.road import CIRCUIT_NAMES, net_path
    from ua_sumo.sim.stop_sign import STOP_SIGN_ROAD

    run = config.experiment
    horizon = (
        config.car_following.duration_s
        if run.kind == "car_following"
        else config.episode.duration_s
    )
    try:
        build_fault(config.faults, horizon_s=horizon)
    except ValueError as e:
        raise ConfigError(f"[faults] {e} (the episodes last {horizon:g} s)") from e
    if run.kind == "car_following":
        if config.detector.kinds or config.mitigation.kind != "none":
            raise ConfigError(
                "[detector] and [mitigation] run in SUMO episodes; the car-following set "
                '(experiment.kind = "car_following") is detected offline over its points: '
                'set detector.kinds = [] and mitigation.kind = "none"'
            )
        return
    try:
        config.detector.check()
    except ValueError as e:
        raise ConfigError(str(e)) from e
    if config.mitigation.kind != "none" and not config.detector.kinds:
        raise ConfigError(
            f"mitigation.kind = {config.mitigation.kind!r} acts on detections, but "
            "detector.kinds is empty"
        )
    watched = config.mitigation.brake_assist.detector
    if config.mitigation.kind == "brake_assist" and watched:
        from ua_sumo.detect.config import DETECTOR_NAMES

        names = [DETECTOR_NAMES[k] for k in config.detector.kinds]
        if watched not in names:
            raise ConfigError(
                f"mitigation.brake_assist.detector = {watched!r} is not one of the configured "
                f"detectors ({', '.join(names)})"
            )
    step = config.sumo.step_s
    n = config.episode.duration_s / step
    if abs(n - round(n)) > 1e-6 or round(n) < 1:
        raise ConfigError(
            f"episode.duration_s = {config.episode.duration_s} s is not a whole number of "
            f"sumo.step_s = {step} s steps"
        )
    roads = run.roads or (config.episode.road,)
    key = "experiment.roads" if run.roads else "episode.road"
    plain = StopSignScenarioParams()
    for name, own in (("duration_s", "episode.duration_s"), ("plant", "episode.plant")):
        if getattr(config.stop_sign, name) != getattr(plain, name):
            raise ConfigError(
                f"stop_sign.{name}: the stop-sign scenario takes its {name} from {own}; set "
                "that instead"
            )
    for road in roads:
        if road == STOP_SIGN_ROAD:
            # The open stop-sign road runs the stop-sign scenario of [stop_sign] (crossing
            # traffic, no background traffic on the approach): one ego.
            if config.episode.egos != 1:
                raise ConfigError(
                    f"{key}: the {STOP_SIGN_ROAD!r} scenario has one ego; episode.egos = "
                    f"{config.episode.egos}"
                )
        elif road not in CIRCUIT_NAMES:
            raise ConfigError(
                f"{key}: road {road!r} is an open road; episodes in traffic need a circuit "
                f"(one of {', '.join(CIRCUIT_NAMES)}) or the {STOP_SIGN_ROAD!r} scenario"
            )
        try:
            net_path(road)
        except (FileNotFoundError, ValueError) as e:
            raise ConfigError(f"{key}: {e}") from e
    if run.trials_per_driver:
        last = run.episodes - 1
        try:
            episode_for(config, last)
        except ValueError as e:
            raise ConfigError(f"experiment.driver_style: {e}") from e
    from ua_sumo.sim.traffic import jam_density_veh_per_km_lane

    jam = jam_density_veh_per_km_lane(config.traffic)
    if config.traffic.density_veh_per_km_lane > jam:
        raise ConfigError(
            f"traffic.density_veh_per_km_lane = {config.traffic.density_veh_per_km_lane} is "
            f"above the jam density {jam:.1f}/km/lane of this vehicle mix"
        )


__all__ = [
    "FINGERPRINT_EXCLUDED",
    "ConfigError",
    "ExperimentConfig",
    "RunParams",
    "config_differences",
    "embedded_default",
    "resolve_config",
    "validate",
]
