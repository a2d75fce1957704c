"""Extra factors for one tick of a windowed graph: a fragment FactorGraph whose latents name
window nodes, ``x`` for the newest tick's ``x`` and ``x_lag3`` for ``x`` three ticks back;
on an affine template a fragment may join any window ticks (a loop closure), on a
nonlinear one one tick or two neighbouring ticks.

The fragment's observed and given inputs are its own (an occasional measurement, a loop
closure's relative pose) and come in the tick's data dict beside the template's. Its
factors stay in the window until the oldest tick they touch is marginalised, when they
join the window's prior, as in GTSAM's fixed-lag smoothers.
"""

from __future__ import annotations

import re

import numpy as np

from ._errors import DataError, DimensionError, ModelError, UnknownNodeError
from ._graph import FactorGraph
from ._window import Block, Coordinates, StepTemplate, TemplatePart, vector

_LAGGED = re.compile(r"^(?P<name>[A-Za-z_][A-Za-z0-9_]*?)_lag(?P<lag>[0-9]+)$")


class Extra:
    """A compiled fragment placed on window ticks; ``ticks`` are absolute tick numbers."""

    def __init__(self, fragment: FactorGraph, template: StepTemplate, newest: int, depth: int):
        if not isinstance(fragment, FactorGraph):
            raise ModelError(f"update(extra=...): give a FactorGraph fragment, got {type(fragment).__name__}")
        self.name = fragment.name
        refs = [_reference(node, template, depth, fragment.name) for node in fragment.latents]
        if not refs:
            raise ModelError(f"extra fragment '{fragment.name}' has no latent naming a window node")
        for node in fragment.inputs:
            if node.name in template.graph.nodes:
                raise ModelError(
                    f"extra fragment '{fragment.name}': input '{node.name}' is also a template node; "
                    "rename it"
                )
        self.ticks = sorted({newest - lag for _, lag, _ in refs})
        z_blocks, offset = [], 0
        for node, _, _ in refs:
            z_blocks.append(Block(node.name, offset, node.size))
            offset += node.size
        w_blocks, offset = [], 0
        for node in fragment.inputs:
            w_blocks.append(Block(node.name, offset, node.size))
            offset += node.size
        self.coords = Coordinates(z_blocks, w_blocks)
        self.part = TemplatePart(self.coords, fragment)
        self._refs = [(newest - lag, block) for _, lag, block in refs]
        self._nr = template.nr
        self.w = np.zeros(0)

    def read_inputs(self, data: dict) -> None:
        """Take the fragment's inputs from the tick's data (named DataErrors, nothing kept on failure)."""
        parts = []
        for b in self.coords.w_blocks:
            if b.name not in data:
                raise DataError(f"update(extra='{self.name}'): data miss the fragment's input '{b.name}'")
            parts.append(vector(data[b.name], b.size, f"update: data['{b.name}']"))
        self.w = np.concatenate(parts) if parts else np.zeros(0)

    @property
    def span(self) -> int:
        """Ticks between the oldest and the newest it touches (0: one tick)."""
        return self.ticks[-1] - self.ticks[0]

    def input_names(self) -> set:
        return {b.name for b in self.coords.w_blocks}

    def embedding(self) -> np.ndarray:
        """E [nf, k * nr]: the fragment's latents as entries of its ticks' window blocks."""
        e = np.zeros((self.coords.n, len(self.ticks) * self._nr))
        for (tick, block), zb in zip(self._refs, self.coords.z_blocks):
            cols = self.ticks.index(tick) * self._nr + block.start + np.arange(block.size)
            e[zb.start + np.arange(zb.size), cols] = 1.0
        return e

    def quadratic(self, blocks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(H, q) over the stacked window blocks of its ticks, linearised at ``blocks`` [k*nr]."""
        e = self.embedding()
        h, q = self.part.quadratic((e @ blocks)[None], self.w[None])
        return e.T @ h[0] @ e, e.T @ q[0]


def _reference(node, template: StepTemplate, depth: int, fragment: str):
    """(node, lag, window block) of a fragment latent named ``x`` or ``x_lag3``."""
    name, lag = node.name, 0
    if name not in template.r_index:
        match = _LAGGED.match(name)
        if match is None or match["name"] not in template.r_index:
            raise UnknownNodeError(
                f"extra fragment '{fragment}': latent '{name}' names no window node; use one of "
                f"{', '.join(template.window_names)}, with _lagK for K ticks back (e.g. "
                f"'{template.window_names[0]}_lag1')"
            )
        name, lag = match["name"], int(match["lag"])
    block = template.r_index[name]
    if node.size != block.size:
        raise DimensionError(
            f"extra fragment '{fragment}': '{node.name}' has {node.size} entries but window node "
            f"'{name}' has {block.size}"
        )
    if lag >= depth:
        raise ModelError(
            f"extra fragment '{fragment}': '{node.name}' is {lag} ticks back, but the window holds "
            f"{depth} tick(s) (lags 0..{depth - 1})"
        )
    return node, lag, block
