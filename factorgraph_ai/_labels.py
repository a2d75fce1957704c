"""Node and factor names as the drawings write them: Greek letters, hats and dots in mathtext.

The rule is the paper's notation, not a table of one model's names: a name's first part
that spells a Greek letter becomes the letter (``mu`` -> mu), ``_hat`` and ``_dot`` become
accents, and the other parts a subscript, so ``mu_g_dot`` reads as a dotted mu with
subscript g, ``x_hat`` as x with a hat and ``y_dq`` as y with subscript dq. Names inside a
factor's name (``p(mu'|mu)``) are written the same way; primes stay primes.
"""

from __future__ import annotations

import re

_GREEK = {
    "alpha", "beta", "gamma", "delta", "epsilon", "zeta", "eta", "theta", "kappa", "lambda",
    "mu", "nu", "xi", "pi", "rho", "sigma", "tau", "phi", "chi", "psi", "omega",
}  # fmt: skip
_ACCENTS = {"hat": r"\hat", "dot": r"\dot", "bar": r"\bar", "tilde": r"\tilde"}
_IDENTIFIER = re.compile(r"[A-Za-z][A-Za-z0-9_]*")


def _base(token: str) -> str:
    return f"\\{token}" if token in _GREEK else token


def math_name(name: str) -> str:
    """One identifier in mathtext, without the enclosing dollars."""
    parts = name.split("_")
    text = _base(parts[0])
    subscript = []
    for part in parts[1:]:
        if part in _ACCENTS:
            text = f"{_ACCENTS[part]}{{{text}}}"
        elif part:
            subscript.append(_base(part))
    return text + (f"_{{{','.join(subscript)}}}" if subscript else "")


def math_label(text: str) -> str:
    """A node's or a factor's name as a matplotlib mathtext string (``$...$``)."""
    body = _IDENTIFIER.sub(lambda m: math_name(m.group(0)), text)
    return "$" + body.replace("|", r"\,|\,") + "$"
