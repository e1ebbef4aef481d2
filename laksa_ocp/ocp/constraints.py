"""The constraint vector of the NLP, block by block, and the names of its rows."""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .protocols import CollocationNlp

#: the constraint blocks evaluated interval by interval through the model; every other
#: block is linear in the NLP variables
NONLINEAR_BLOCKS = ("collocation", "output_bounds")


@dataclass
class Block:
    """A named block of constraint rows."""

    name: str
    start: int
    size: int


@dataclass
class Constraints:
    """Constraint blocks ``lbg <= g <= ubg`` in the order they are added."""

    blocks: list[Block] = field(default_factory=list)
    g: list[ca.MX] = field(default_factory=list)
    lbg: list[np.ndarray] = field(default_factory=list)
    ubg: list[np.ndarray] = field(default_factory=list)

    def add(self, name: str, expr: ca.MX, lo, hi) -> None:
        expr = ca.vec(expr)
        n = expr.numel()
        self.blocks.append(Block(name, sum(b.size for b in self.blocks), n))
        self.g.append(expr)
        self.lbg.append(np.broadcast_to(lo, (n,)).astype(float))
        self.ubg.append(np.broadcast_to(hi, (n,)).astype(float))


def assemble(
    tr: CollocationNlp, Xs: list[ca.MX], XN: ca.MX, res: ca.MX, x_end: ca.MX, bnd: ca.MX
) -> Constraints:
    """Every constraint of the transcription: collocation residuals, continuity,
    periodicity, phase fixing, boundary values, waypoints and output bounds."""
    spec, N, d = tr.spec, tr.N, tr.d
    c = Constraints()
    c.add("collocation", res, 0.0, 0.0)
    starts = ca.horzcat(*[X[:, 0] for X in Xs[1:]], XN)
    c.add("continuity", x_end - starts, 0.0, 0.0)
    x0 = Xs[0][:, 0]
    if spec.periodic:
        c.add("periodicity", XN - x0, tr.winding_offsets, tr.winding_offsets)
    if spec.half_period_mirror:
        k = half_period_node(tr)
        sign = np.array([-1.0 if n in spec.half_period_mirror else 1.0 for n in tr.state_names])
        c.add("half_period_mirror", Xs[k][:, 0] - sign * x0, 0.0, 0.0)
    if spec.phase_fix:
        name, val = spec.phase_fix
        i = tr.state_names.index(name)
        c.add(
            f"phase_fix:{name}",
            x0[i],
            val / tr.si(tr.state_quantity(name)),
            val / tr.si(tr.state_quantity(name)),
        )
    for name, val in spec.initial.items():
        i = tr.state_names.index(name)
        vv = val / tr.si(tr.state_quantity(name))
        c.add(f"initial:{name}", x0[i], vv, vv)
    for name, val in spec.final.items():
        i = tr.state_names.index(name)
        vv = val / tr.si(tr.state_quantity(name))
        c.add(f"final:{name}", XN[i], vv, vv)
    for wp in spec.waypoints:
        i = tr.state_names.index(wp.name)
        k = tr.boundary_index(wp.fraction)
        node = XN if k == N else Xs[k][:, 0]
        sc = tr.si(tr.state_quantity(wp.name))
        c.add(f"waypoint:{wp.name}@{wp.fraction:g}", node[i], wp.lower / sc, wp.upper / sc)
    if tr.n_bounded:
        lo = np.tile([b.lower for b in tr.output_bounds], d)
        hi = np.tile([b.upper for b in tr.output_bounds], d)
        c.add("output_bounds", bnd, np.tile(lo, N), np.tile(hi, N))
    return c


def half_period_node(tr: CollocationNlp) -> int:
    """Index of the interval boundary at exactly half the horizon (an error if none)."""
    k = tr.boundary_index(0.5)
    edges = np.concatenate([[0.0], np.cumsum(tr.fractions)])
    if not 0 < k < tr.N or abs(edges[k] - 0.5) > 1e-9:
        raise ValueError(
            f"half_period_mirror needs an interval boundary at half the horizon; the grid of "
            f"{tr.N} intervals has none (use an even number of equal intervals)"
        )
    return k


def violations(tr: CollocationNlp, g: np.ndarray, top: int = 5) -> list[tuple[str, float]]:
    """The worst-violated constraints by name."""
    g = np.asarray(g, float).ravel()
    viol = np.maximum(np.maximum(tr.lbg - g, g - tr.ubg), 0.0)
    out = []
    for i in np.argsort(-viol)[:top]:
        if viol[i] <= 0:
            break
        out.append((constraint_name(tr, int(i)), float(viol[i])))
    return out


def constraint_name(tr: CollocationNlp, i: int) -> str:
    for b in tr.blocks:
        if b.start <= i < b.start + b.size:
            r = i - b.start
            if b.name == "collocation":
                per = tr.nx * tr.d
                k, r2 = divmod(r, per)
                j, s = divmod(r2, tr.nx)
                return f"collocation[interval {k}, point {j + 1}, state {tr.state_names[s]}]"
            if b.name == "continuity":
                k, s = divmod(r, tr.nx)
                return f"continuity[interval {k}, state {tr.state_names[s]}]"
            if b.name in ("periodicity", "half_period_mirror"):
                return f"{b.name}[{tr.state_names[r]}]"
            if b.name == "output_bounds":
                per = tr.n_bounded * tr.d
                k, r2 = divmod(r, per)
                j, s = divmod(r2, tr.n_bounded)
                return f"bound {tr.bound_labels[s]} [interval {k}, point {j + 1}]"
            return b.name
    return f"constraint {i}"
