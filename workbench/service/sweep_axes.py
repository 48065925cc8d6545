"""The axes of a parameter sweep: each a list of values, parsed from the command line's
``--bias -0.3:0:4`` (start:stop:count), ``--weight 0,0.5,1`` (a list) or ``--bias -0.1`` (one
value), and the grid of members they span (every combination, the first axis slowest).

Every member is checked against its case before anything is stored or started: the design
limits of :mod:`workbench.design` (bias, weight, angles), the case's own parameter ranges
(``--param n_streamwise=24:40:3``), the angles a case locks and the start shapes it has.
"""

from __future__ import annotations

import itertools
import math
import re
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from solver.gradient_fits import DEFAULT_GRADIENT
from static_cases import CASE_NAMES
from workbench.design import DISSERTATION_GRADIENT, DesignSettings, build_design_case, configured_problem

#: the design axes a sweep can vary besides the case's own parameters, in table order
DESIGN_AXES = ("bias", "weight", "alpha1", "alpha2")
#: the start shape of the case itself; other start values name a start shape the case has
#: (the wing's "indented") or a stored run whose last iterate is the start
ORIGINAL_START = "original"
#: more members than this is surely a typo in a count (a 10 x 10 x 10 study is 1000 runs)
MAX_MEMBERS = 1000


def parse_names(name: str, text: str) -> list[str]:
    """``a,b`` as a list of names (the values of a case parameter that is a choice, such as
    ``stratford_edges=tapered,full``); ValueError saying what is wrong."""
    names = [v.strip() for v in text.split(",")]
    if not all(re.fullmatch(r"[A-Za-z_][A-Za-z0-9_-]*", v) for v in names):
        raise ValueError(
            f"--{name} {text!r}: give a value, a list v1,v2,... or a range start:stop:count, "
            "or the names of a choice (a,b)."
        )
    if len(set(names)) != len(names):
        raise ValueError(f"--{name} {text!r} repeats a value: each member would be run twice.")
    return names


def parse_values(name: str, text: str) -> list[float]:
    """``a:b:n`` (n values from a to b), ``v1,v2,...`` or ``v``; ValueError saying what is wrong."""
    text = text.strip()
    form = f"--{name} {text!r}: give a value, a list v1,v2,... or a range start:stop:count"
    try:
        if ":" in text:
            parts = text.split(":")
            if len(parts) != 3:
                raise ValueError
            start, stop, count = float(parts[0]), float(parts[1]), int(parts[2])
        else:
            values = [float(v) for v in text.split(",")]
    except ValueError:
        raise ValueError(f"{form}.") from None
    if ":" in text:
        if count < 1:
            raise ValueError(f"{form} with count >= 1; got count {count}.")
        values = [float(v) for v in np.linspace(start, stop, count)]
    if not values or not all(math.isfinite(v) for v in values):
        raise ValueError(f"{form} (finite numbers).")
    if len(set(values)) != len(values):
        raise ValueError(f"--{name} {text!r} repeats a value: each member would be run twice.")
    return [round(v, 12) for v in values]  # -0.1 from linspace prints as -0.1, not -0.09999…


@dataclass(frozen=True)
class SweepAxes:
    """What a sweep varies: design axes, case parameters and start shapes, each a value list.

    ``design`` maps "bias", "weight", "alpha1", "alpha2" to values; ``params`` maps case
    parameter names to values; ``starts`` is ["original"] or stored run ids to start from.
    """

    case: str
    design: dict[str, list[float]] = field(default_factory=dict)
    params: dict[str, list[Any]] = field(default_factory=dict)
    starts: list[str] = field(default_factory=lambda: [ORIGINAL_START])
    #: the case file of an own body (``spec_to_dict``); ``case`` is then its name
    own_case: dict | None = None
    #: the surface-gradient fit of every member (DesignSettings.gradient)
    gradient: str = DEFAULT_GRADIENT

    def names(self) -> list[str]:
        return [*self.design, *self.params, "start"]

    def members(self) -> list[dict[str, Any]]:
        """Every combination as {axis name: value}, the first axis slowest."""
        names = self.names()
        lists: list[list[Any]] = [*self.design.values(), *self.params.values(), self.starts]
        return [dict(zip(names, combo)) for combo in itertools.product(*lists)]

    def varied(self) -> list[str]:
        """The axes with more than one value (the plot has one panel for each)."""
        lists: dict[str, list[Any]] = {**self.design, **self.params, "start": self.starts}
        return [name for name, values in lists.items() if len(values) > 1]

    def to_json(self) -> dict[str, Any]:
        own = {} if self.own_case is None else {"own_case": self.own_case}
        return {
            "case": self.case,
            "design": self.design,
            "params": self.params,
            "starts": self.starts,
            "gradient": self.gradient,
            **own,
        }

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> SweepAxes:
        """The axes of a stored sweep (one stored before sweeps named a fit ran the first-order
        one: DesignSettings.from_dict reads its members so)."""
        return cls(
            data["case"],
            dict(data["design"]),
            dict(data["params"]),
            list(data["starts"]),
            data.get("own_case"),
            data.get("gradient", DISSERTATION_GRADIENT),
        )


def member_settings(
    case: str,
    values: dict[str, Any],
    params: dict[str, Any],
    own_case: dict | None = None,
    gradient: str = DEFAULT_GRADIENT,
) -> DesignSettings:
    """The design settings of one member (its case parameters are the varied ones)."""
    alphas = None
    if "alpha1" in values or "alpha2" in values:
        base = list(
            build_design_case(DesignSettings(case, params, own_case=own_case)).problem.flow.alphas_deg
        )
        for i, name in enumerate(("alpha1", "alpha2")):
            if name in values:
                if i >= len(base):
                    raise ValueError(f"case {case!r} has one design angle: --alpha2 does not apply.")
                base[i] = float(values[name])
        alphas = tuple(base)
    return DesignSettings(
        case, params, values.get("bias"), values.get("weight"), alphas, own_case=own_case, gradient=gradient
    )


def _member_params(axes: SweepAxes, values: dict[str, Any], kinds: dict[str, type]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name in axes.params:
        value = values[name]
        if (kinds[name] is str) != isinstance(value, str):
            wanted = "one of its names" if kinds[name] is str else "numbers"
            raise ValueError(f"--param {name} takes {wanted}; got {value!r}.")
        if kinds[name] is int:
            if value != int(value):
                raise ValueError(f"--param {name} takes whole numbers; got {value:g}.")
            value = int(value)
        out[name] = value
    return out


def default_case(axes: SweepAxes):
    """The sweep's case with its default parameters (built once per plan), or ValueError."""
    if axes.own_case is None and axes.case not in CASE_NAMES:
        raise ValueError(f"unknown case {axes.case!r}; the cases are {', '.join(CASE_NAMES)}.")
    return build_design_case(DesignSettings(axes.case, own_case=axes.own_case))


def case_start_names(default) -> set[str]:
    """The start shapes the case (``default_case``) names itself besides the original."""
    return set(default.extra.get("start_shapes", {}))


def check_members(
    axes: SweepAxes, start_shapes: dict[str, list[float]], default=None
) -> list[dict[str, Any]]:
    """Every member with its settings, checked against its case: [{"values", "settings", "k0"}].

    ``start_shapes`` maps each start run id to its control points; a start the case names
    itself (``case.extra["start_shapes"]``, e.g. the wing's "indented") is taken from each
    member's own case, so it follows a mesh-density axis. ValueError (one line, naming the
    axis and the allowed range) for the first member the case refuses. ``default``: the
    case from :func:`default_case`, when the caller has built it already.
    """
    default = default_case(axes) if default is None else default
    if default.params is None and axes.params:
        raise ValueError(f"case {axes.case!r} has no parameters to vary.")
    kinds: dict[str, type] = {}
    fields = getattr(type(default.params), "__dataclass_fields__", {})
    for name in axes.params:
        if name not in fields:
            known = ", ".join(n for n in fields if not n.isupper())
            raise ValueError(f"case {axes.case!r} has no parameter {name!r}; it has {known}.")
        value = getattr(default.params, name)
        kinds[name] = int if isinstance(value, int) else str if isinstance(value, str) else float
    members = list(axes.members())
    if len(members) > MAX_MEMBERS:
        raise ValueError(f"the sweep has {len(members)} members, more than {MAX_MEMBERS}: use fewer values.")
    checked = []
    built: dict[str, Any] = {}
    for values in members:
        params = _member_params(axes, values, kinds)
        settings = member_settings(axes.case, values, params, axes.own_case, axes.gradient)
        key = repr(sorted(params.items()))
        if key not in built:
            built[key] = build_design_case(settings)  # the case checks its parameter ranges
        case = built[key]
        configured_problem(case, settings)  # the case refuses angles or weights it cannot take
        n_design = case.problem.deformation.n_design
        if n_design == 0:
            raise ValueError(f"case {axes.case!r} has no control points to optimise.")
        k0 = None
        own_starts = case.extra.get("start_shapes", {})
        if values["start"] in own_starts:
            k0 = [float(v) for v in own_starts[values["start"]]]
        elif values["start"] != ORIGINAL_START:
            k0 = start_shapes[values["start"]]
            if len(k0) != n_design:
                raise ValueError(
                    f"--start {values['start']}: that run has {len(k0)} control points but this "
                    f"member of case {axes.case!r} has {n_design}."
                )
        checked.append({"values": {**values, **params}, "settings": settings, "k0": k0})
    return checked
