"""Experiments and ablations as data (the paper's Sec. 5 set-ups), loaded from TOML.

An experiment file names a scenario generator and its options, the sweep (fleet sizes, NFZ
counts, obstacle densities, seeds), the time limit and the variants to run. A variant is a
named set of :class:`~dtapp.config.PlanConfig` values (plugin names included), defined in the
shared ``variants.toml`` or in the file's own ``[define.NAME]`` tables, and chosen by the
file's ``variants`` list (default: the ones it defines); nothing is a code branch.
``[[paper]]`` rows hold the paper's own figures for the summary.

Every mistake is reported as one line naming the file and the TOML key.
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from dtapp.config import PlanConfig

GENERATORS = ("mcs", "city")
_PLAN_FIELDS = {f.name for f in dataclasses.fields(PlanConfig)} - {"time_limit", "seed"}
_VARIANT_META = {"label", "description", "base"}


class SpecError(ValueError):
    """A bad experiment file: the message names the file and the key."""


@dataclass(frozen=True)
class Variant:
    """A named set of plan-config values."""

    name: str
    label: str
    description: str
    values: dict[str, Any]

    def config(self, time_limit: float, seed: int) -> PlanConfig:
        return PlanConfig(**self.values, time_limit=time_limit, seed=seed)


@dataclass(frozen=True)
class PaperFigure:
    """One of the paper's figures: success % and runtime mean/std for some cells."""

    variants: tuple[str, ...]
    agents: int
    nfz: int
    density: float | None
    success: float
    runtime_mean: float
    runtime_std: float


@dataclass(frozen=True)
class Task:
    """One run: a variant on one generated instance."""

    experiment: str
    variant: Variant
    generator: str
    options: dict[str, Any]
    agents: int
    nfz: int
    density: float | None
    seed: int
    time_limit: float

    @property
    def key(self) -> tuple[str, str, int, int, str, int]:
        """What identifies the run in ``results.csv`` (resume skips rows with this key)."""
        density = "" if self.density is None else f"{self.density:g}"
        return (self.experiment, self.variant.name, self.agents, self.nfz, density, self.seed)

    def generator_options(self) -> dict[str, Any]:
        opts = dict(self.options, agents=self.agents, nfz=self.nfz, seed=self.seed)
        if self.density is not None:
            opts["density"] = self.density
        return opts


@dataclass(frozen=True)
class Experiment:
    """A sweep of variants over generated instances."""

    name: str
    title: str
    description: str
    generator: str
    options: dict[str, Any]
    agents: tuple[int, ...]
    nfz: tuple[int, ...]
    density: tuple[float | None, ...]
    seeds: int
    time_limit: float
    time_limits: dict[int, float]
    variants: tuple[Variant, ...]
    paper: tuple[PaperFigure, ...] = field(default=())
    paper_reading: str = ""
    """The paper's own reading of the figure this experiment reproduces (for the summary)."""

    def limit_for(self, agents: int) -> float:
        return self.time_limits.get(agents, self.time_limit)

    def tasks(self) -> list[Task]:
        """Every run, in sweep order (size, NFZs, density, seed, then variant)."""
        return [
            Task(
                self.name,
                v,
                self.generator,
                self.options,
                n,
                k,
                d,
                seed,
                self.limit_for(n),
            )
            for n in self.agents
            for k in self.nfz
            for d in self.density
            for seed in range(1, self.seeds + 1)
            for v in self.variants
        ]

    def narrowed(
        self,
        *,
        agents: list[int] | None = None,
        seeds: int | None = None,
        nfz: list[int] | None = None,
        variants: list[str] | None = None,
        time_limit: float | None = None,
    ) -> Experiment:
        """The same experiment with the command line's overrides."""
        chosen = self.variants
        if variants is not None:
            known = {v.name: v for v in self.variants}
            missing = [name for name in variants if name not in known]
            if missing:
                raise SpecError(
                    f"--variants: {missing[0]!r} is not a variant of {self.name} "
                    f"(it has {', '.join(known)})"
                )
            chosen = tuple(known[name] for name in variants)
        if seeds is not None and seeds < 1:
            raise SpecError(f"--seeds: must be >= 1, got {seeds}")
        if time_limit is not None and not time_limit > 0:
            raise SpecError(f"--time-limit: must be > 0, got {time_limit}")
        for flag, values in (("--agents", agents), ("--nfz", nfz)):
            if values is not None and any(v < (1 if flag == "--agents" else 0) for v in values):
                raise SpecError(f"{flag}: bad value in {values}")
        return dataclasses.replace(
            self,
            agents=tuple(agents) if agents is not None else self.agents,
            nfz=tuple(nfz) if nfz is not None else self.nfz,
            seeds=seeds if seeds is not None else self.seeds,
            variants=chosen,
            time_limit=time_limit if time_limit is not None else self.time_limit,
            time_limits={} if time_limit is not None else self.time_limits,
        )


def builtin_names() -> list[str]:
    """The experiments and ablations shipped with dtapp (``exp1`` .. ``exp4``, ablations)."""
    root = resources.files(__package__)
    names = []
    for folder in ("experiments", "ablations"):
        names += sorted(
            p.name.removesuffix(".toml")
            for p in root.joinpath(folder).iterdir()
            if p.name.endswith(".toml")
        )
    return names


def load(name_or_path: str) -> Experiment:
    """A built-in experiment or ablation by name, or a TOML file by path."""
    root = resources.files(__package__)
    for folder in ("experiments", "ablations"):
        candidate = root.joinpath(folder, f"{name_or_path}.toml")
        if candidate.is_file():
            return parse(candidate.read_text(encoding="utf-8"), f"{name_or_path}.toml")
    path = Path(name_or_path)
    if not path.is_file():
        raise SpecError(
            f"EXPERIMENT: {name_or_path!r} is neither a built-in "
            f"({', '.join(builtin_names())}) nor a TOML file"
        )
    return parse(path.read_text(encoding="utf-8"), path.name)


def shared_variants() -> dict[str, Variant]:
    text = resources.files(__package__).joinpath("variants.toml").read_text(encoding="utf-8")
    return _variants(
        _toml(text, "variants.toml").get("variants", {}), "variants.toml: variants", {}
    )


def parse(text: str, where: str) -> Experiment:
    """The experiment in ``text`` (``where`` names it in errors)."""
    doc = _toml(text, where)
    r = _Reader(doc, where)
    generator = r.string("generator")
    if generator not in GENERATORS:
        raise SpecError(f"{where}: generator: must be one of {', '.join(GENERATORS)}")
    pool = shared_variants()
    defined = r.table("define")
    pool.update(_variants(defined, f"{where}: define", pool))
    names = r.items("variants", str) if "variants" in doc else list(defined)
    if not names:
        raise SpecError(f"{where}: variants: none given")
    for name in names:
        if name not in pool:
            raise SpecError(f"{where}: variants: unknown variant {name!r}")
    density = r.items("density", float) if "density" in doc else []
    if density and generator != "mcs":
        raise SpecError(f"{where}: density: only the mcs generator has an obstacle density")
    options = r.table("generator_options")
    if generator == "mcs" and not density:  # recorded as the instance's real density
        density = [float(options.get("density", _mcs_default_density()))]
    options.pop("density", None)
    limits = r.table("time_limits")
    try:
        time_limits = {int(k): float(v) for k, v in limits.items()}
    except (TypeError, ValueError):
        raise SpecError(f"{where}: time_limits: keys are fleet sizes, values seconds") from None
    experiment = Experiment(
        name=r.string("name"),
        title=r.string("title", default=r.string("name")),
        description=r.string("description", default=""),
        generator=generator,
        options=options,
        agents=tuple(r.items("agents", int)),
        nfz=tuple(r.items("nfz", int)) if "nfz" in doc else (0,),
        density=tuple(density) if density else (None,),
        seeds=r.integer("seeds"),
        time_limit=r.number("time_limit"),
        time_limits=time_limits,
        variants=tuple(pool[n] for n in names),
        paper=tuple(_paper(row, f"{where}: paper[{i}]") for i, row in enumerate(r.rows("paper"))),
        paper_reading=r.string("paper_reading", default=""),
    )
    if experiment.seeds < 1 or not experiment.agents or experiment.time_limit <= 0:
        raise SpecError(f"{where}: seeds, agents and time_limit must be positive")
    return experiment


def _mcs_default_density() -> float:
    from dtapp.plugin_manager import default_parts

    return float(default_parts()["generator"].create("mcs").config_type().density)


def _toml(text: str, where: str) -> dict[str, Any]:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"{where}: not valid TOML: {exc}") from None


def _variants(table: dict[str, Any], where: str, known: dict[str, Variant]) -> dict[str, Variant]:
    """The variants of ``table``; ``base = "NAME"`` starts one from the values of a variant
    in ``known`` or defined above it in ``table`` (an ablation: one option changed)."""
    out: dict[str, Variant] = {}
    for name, body in table.items():
        at = f"{where}.{name}"
        if not isinstance(body, dict):
            raise SpecError(f"{at}: must be a table")
        values = {k: v for k, v in body.items() if k not in _VARIANT_META}
        if "base" in body:
            ref = body["base"]
            base = (out.get(ref) or known.get(ref)) if isinstance(ref, str) else None
            if base is None:
                raise SpecError(f"{at}.base: unknown variant {ref!r}")
            values = {**base.values, **values}
        for key in values:
            if key not in _PLAN_FIELDS:
                raise SpecError(
                    f"{at}.{key}: not a plan option ({', '.join(sorted(_PLAN_FIELDS))})"
                )
        try:
            PlanConfig(**values)
        except (TypeError, ValueError) as exc:
            raise SpecError(f"{at}: {exc}") from None
        out[name] = Variant(
            name, str(body.get("label", name)), str(body.get("description", "")), values
        )
    return out


def _paper(row: dict[str, Any], at: str) -> PaperFigure:
    r = _Reader(row, at)
    runtime = r.items("runtime", float)
    if len(runtime) != 2:
        raise SpecError(f"{at}.runtime: [mean, std]")
    return PaperFigure(
        variants=tuple(r.items("variants", str)),
        agents=r.integer("agents"),
        nfz=r.integer("nfz", default=0),
        density=r.number("density") if "density" in row else None,
        success=r.number("success"),
        runtime_mean=runtime[0],
        runtime_std=runtime[1],
    )


class _Reader:
    def __init__(self, doc: dict[str, Any], where: str) -> None:
        self.doc, self.where = doc, where

    def _get(self, key: str, default: Any) -> Any:
        if key not in self.doc:
            if default is None:
                raise SpecError(f"{self.where}: {key}: missing")
            return default
        return self.doc[key]

    def string(self, key: str, default: str | None = None) -> str:
        value = self._get(key, default)
        if not isinstance(value, str):
            raise SpecError(f"{self.where}: {key}: must be a string")
        return value

    def integer(self, key: str, default: int | None = None) -> int:
        value = self._get(key, default)
        if not isinstance(value, int) or isinstance(value, bool):
            raise SpecError(f"{self.where}: {key}: must be an integer")
        return value

    def number(self, key: str, default: float | None = None) -> float:
        value = self._get(key, default)
        if not isinstance(value, int | float) or isinstance(value, bool):
            raise SpecError(f"{self.where}: {key}: must be a number")
        return float(value)

    def items(self, key: str, kind: type) -> list[Any]:
        value = self._get(key, None)

        def fits(v: Any) -> bool:
            return not isinstance(v, bool) and (
                isinstance(v, kind) or (kind is float and isinstance(v, int))
            )

        if not isinstance(value, list) or not all(fits(v) for v in value):
            raise SpecError(f"{self.where}: {key}: must be a list of {kind.__name__}")
        return [kind(v) for v in value]

    def table(self, key: str) -> dict[str, Any]:
        value = self.doc.get(key, {})
        if not isinstance(value, dict):
            raise SpecError(f"{self.where}: {key}: must be a table")
        return dict(value)

    def rows(self, key: str) -> list[dict[str, Any]]:
        value = self.doc.get(key, [])
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            raise SpecError(f"{self.where}: {key}: must be an array of tables")
        return value
