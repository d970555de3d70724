"""The ``[detector]`` table: which UA detectors run online in an episode's detector slot.

Each ego gets its own instances (detectors keep per-ego state). The kinds:

* ``sequential``: the data-driven cascade of section 2.4.4 (``ua_sumo.detect.online``), from
  the weights shipped with the package or from ``sequential_weights``;
* ``model_based``: the rational-driver copy of section 3.4 (``ua_sumo.detect.model_based``);
* ``fused``: the two combined (``ua_sumo.detect.fusion``).

Construction is lazy (torch-free imports happen only for the kinds asked for), and
``check`` refuses unknown kinds and missing weight folders before any episode starts.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

from ua_sumo.components import Detector

DETECTOR_NAMES = {"sequential": "seqdet", "model_based": "mbdet", "fused": "fused"}
"""Kind -> the detector's name (the prefix of its trace columns, what a mitigation watches)."""
DETECTOR_KINDS = tuple(DETECTOR_NAMES)


@dataclass(frozen=True, slots=True)
class DetectorConfig:
    """The detectors of every ego."""

    kinds: tuple[str, ...] = ()
    """Detectors to run, each at most once (``DETECTOR_KINDS``); empty: none."""
    sequential_weights: str = ""
    """Folder of a trained cascade (``python -m ua_sumo.detect.train --out DIR``); empty: the
    detector shipped with the package."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "kinds", tuple(self.kinds))
        for kind in self.kinds:
            if kind not in DETECTOR_KINDS:
                raise ValueError(
                    f"unknown detector kind {kind!r} in detector.kinds; known: "
                    f"{', '.join(DETECTOR_KINDS)}"
                )
        if len(set(self.kinds)) != len(self.kinds):
            raise ValueError(f"detector.kinds names a detector twice: {list(self.kinds)}")

    def weights_digest(self) -> str:
        """SHA-256 (16 hex digits) of the weight files the configured detectors load: the
        cascade's (``sequential_weights`` or the shipped ones) and, for ``fused``, the shipped
        ones; empty when no detector loads weights. It goes into the experiment's fingerprint:
        retrained weights behind the same config are another experiment, whose episodes must
        not be mixed with the old ones in one output folder."""
        from ua_sumo.detect.default import WEIGHT_FILES, default_weights_dir

        dirs = []
        if "sequential" in self.kinds:
            dirs.append(Path(self.sequential_weights) if self.sequential_weights else None)
        if "fused" in self.kinds:
            dirs.append(None)
        if not dirs:
            return ""
        h = hashlib.sha256()
        for d in dirs:
            root = d if d is not None else default_weights_dir()
            for name in WEIGHT_FILES:
                f = root / name
                h.update(name.encode())
                h.update(f.read_bytes() if f.is_file() else b"missing")
        return h.hexdigest()[:16]

    def check(self) -> None:
        """Refuse, before work starts, weights that are not there."""
        if self.sequential_weights and "sequential" in self.kinds:
            path = Path(self.sequential_weights)
            if not path.is_dir():
                raise ValueError(
                    f"detector.sequential_weights: no folder {self.sequential_weights!r} "
                    "(train one with python -m ua_sumo.detect.train)"
                )


def build_detectors(config: DetectorConfig, step_s: float = 0.02) -> tuple[Detector, ...]:
    """Fresh detector instances for one ego of a loop stepping every ``step_s`` [s], in the
    order of ``config.kinds``."""
    out: list[Detector] = []
    for kind in config.kinds:
        if kind == "sequential":
            from ua_sumo.detect.default import default_sequential_detector

            out.append(
                default_sequential_detector(
                    config.sequential_weights or None, name=DETECTOR_NAMES[kind], step_s=step_s
                )
            )
        elif kind == "model_based":
            from ua_sumo.detect.model_based import ModelBasedDetector, ModelBasedParams

            out.append(ModelBasedDetector(ModelBasedParams()))
        else:
            from ua_sumo.detect.fusion import FusedDetector

            out.append(FusedDetector.default())
        if out[-1].name != DETECTOR_NAMES[kind]:
            raise RuntimeError(f"the {kind} detector is named {out[-1].name!r}, not "
                               f"{DETECTOR_NAMES[kind]!r}")  # fmt: skip
    return tuple(out)


__all__ = ["DETECTOR_KINDS", "DETECTOR_NAMES", "DetectorConfig", "build_detectors"]
