"""The settings that decide a simulated study's results, and how a folder's differ from a run's."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from hsc.study.design import StudyDesign


def stored_levels(text: str | None) -> tuple[str, ...]:
    """The study row's ``autonomy_levels`` as a tuple: () for a folder of one level (the parameter
    set's), including folders made before the column existed."""
    return tuple(text.split(",")) if text else ()


@dataclass(frozen=True)
class StudyConfig:
    """Everything that decides a simulated study's results; a folder accepts only its own."""

    subjects: int
    seed: int
    seed_scheme: str
    practice: bool
    timeout: float
    params_toml: str
    param_hash: str
    layout: str
    layout_hash: str
    rates_json: str
    trial_fn: str
    package_version: str
    autonomy_levels: tuple[str, ...] = ()  # the S conditions' levels; () or one: the parameters' level

    CHECKED = ("subjects", "seed", "seed_scheme", "practice", "timeout", "param_hash", "layout_hash", "rates_json",
               "trial_fn", "package_version", "autonomy_levels")
    LABELS = {"subjects": "number of subjects (--subjects)", "seed": "study seed (--seed)",
              "seed_scheme": "seed scheme (--seed-scheme)",
              "practice": "practice trial (--practice)", "timeout": "trial timeout (--timeout)",
              "param_hash": "system parameters (hash of the parameter TOML)", "layout_hash": "scene layout",
              "rates_json": "loop rates", "trial_fn": "trial function", "package_version": "hsc version",
              "autonomy_levels": "autonomy levels (--autonomy)"}

    @property
    def design(self) -> StudyDesign:
        return StudyDesign(self.subjects, self.seed, self.practice, self.seed_scheme, self.autonomy_levels)

    @classmethod
    def from_study_row(cls, info: Mapping[str, Any]) -> StudyConfig:
        """The configuration stored in the ``study`` row of a simulated study."""
        return cls(
            subjects=info["subjects"], seed=info["study_seed"], seed_scheme=info["seed_scheme"],
            practice=bool(info["practice"]),
            timeout=info["timeout"], params_toml=info["params_toml"], param_hash=info["param_hash"],
            layout=info["layout"], layout_hash=info["layout_hash"], rates_json=info["rates_json"],
            trial_fn=info["trial_fn"], package_version=info["package_version"],
            autonomy_levels=stored_levels(info.get("autonomy_levels")))

    @property
    def levels_vary(self) -> bool:
        return len(self.autonomy_levels) > 1

    @property
    def levels_text(self) -> str:
        """The study's autonomy levels as ``--autonomy`` takes them (one level: the parameters')."""
        if self.autonomy_levels:
            return ",".join(self.autonomy_levels)
        import tomllib

        return str(tomllib.loads(self.params_toml).get("control", {}).get("autonomy", "pointing"))

    def differences(self, wanted: StudyConfig) -> list[str]:
        """One line per checked setting in which ``wanted`` differs from this (the folder's) one."""
        diffs = []
        for name in StudyConfig.CHECKED:
            have, want = getattr(self, name), getattr(wanted, name)
            if have != want:
                if name == "param_hash":
                    have, want = have[:12], want[:12]
                diffs.append(f"  {StudyConfig.LABELS[name]}: folder has {have!r}, this run asks for {want!r}")
        return diffs
