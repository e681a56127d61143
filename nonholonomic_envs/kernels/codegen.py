"""Source generation for the compiled row kernels: sympy expressions to numba-ready Python.

A kernel module is written as Python source (the sympy model's expressions printed after
common-subexpression elimination, plus the templates of `kernels.step`), saved under the
kernel cache directory with the SHA-256 of its text in its name, and imported from there.
numba's on-disk cache (`cache=True`) keys compiled machine code by that file, so a kernel is
compiled once per machine and per model structure, not once per process: a second process
that builds the same env imports the module and loads the machine code.

The directory is `$NONHOLONOMIC_ENVS_KERNEL_CACHE`, else `$XDG_CACHE_HOME/nonholonomic-envs/kernels`,
else `~/.cache/nonholonomic-envs/kernels`. Files are written atomically (a temporary file
renamed), so concurrent processes (Ray workers, pytest-xdist) never import a partial file.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
import tempfile
from pathlib import Path
from types import ModuleType
from typing import Iterable, Sequence

import sympy as sp
from sympy.printing.pycode import PythonCodePrinter

__all__ = ["Wrap", "Sinc", "row_source", "load_module", "cache_dir", "KernelPrinter"]


class Wrap(sp.Function):
    """wrap(a) = (a + pi) mod 2 pi - pi, the angle wrap of `systems.base.wrap_angle`, as a sympy
    function, so a model's goal-frame error and shape angles are expressions too."""

    nargs = 1


class Sinc(sp.Function):
    """sin(x)/x with sinc(0) = 1 (`integrators.sinc`), for exact flows such as the unicycle's arc."""

    nargs = 1

    def _eval_rewrite_as_sin(self, x: sp.Expr, **kwargs) -> sp.Expr:
        return sp.Piecewise((sp.sin(x) / x, sp.Ne(x, 0)), (1, True))


class KernelPrinter(PythonCodePrinter):
    """Python code for numba: math-module functions, `wrap(.)`, floats printed exactly (repr)."""

    def _print_Wrap(self, expr: Wrap) -> str:
        return f"wrap({self._print(expr.args[0])})"

    def _print_Sinc(self, expr: Sinc) -> str:
        return f"sinc({self._print(expr.args[0])})"

    def _print_Float(self, expr: sp.Float) -> str:
        return repr(float(expr))

    def _print_Rational(self, expr: sp.Rational) -> str:
        # p/q in double precision: the literal of the nearest float (not a runtime division)
        return repr(float(expr))

    def _print_Half(self, expr) -> str:
        return "0.5"

    def _print_Integer(self, expr: sp.Integer) -> str:
        return f"{int(expr)}.0"

    def _print_Pow(self, expr: sp.Pow, rational: bool = False) -> str:
        b, e = expr.args
        if e == 2:
            s = self.parenthesize(b, 60)
            return f"{s}*{s}"
        if e == -1:
            return f"1.0/{self.parenthesize(b, 60)}"
        if e == sp.Rational(1, 2):
            return f"math.sqrt({self._print(b)})"
        return super()._print_Pow(expr, rational=rational)


def row_source(name: str, outputs: Sequence[sp.Expr], inputs: Sequence[tuple[str, Sequence[sp.Symbol]]], *, decorator: str = "@njit(**INLINE)") -> str:
    """Source of `def name(<arrays>): return (<outputs>)` computing `outputs` from scalar loads.

    `inputs` are (array argument name, its symbols): symbol k of argument `q` is read as
    `q[k]`. The outputs are simplified only by `sp.cse` (no reordering beyond it), so the
    arithmetic is the model's as written, with shared subterms computed once."""
    printer = KernelPrinter({"fully_qualified_modules": True, "standard": "python3"})
    names: dict[sp.Symbol, sp.Symbol] = {}
    lines = [decorator] if decorator else []
    lines.append(f"def {name}({', '.join(arg for arg, _ in inputs)}):")
    for arg, symbols in inputs:
        for k, s in enumerate(symbols):
            local = sp.Symbol(f"{arg}_{k}")
            names[s] = local
            lines.append(f"    {local} = {arg}[{k}]")
    exprs = [sp.sympify(e).xreplace(names) for e in outputs]
    temps, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("c_"), order="none")
    for sym, expr in temps:
        lines.append(f"    {sym} = {printer.doprint(expr)}")
    lines.append(f"    return ({', '.join(printer.doprint(e) for e in reduced)}{',' if len(reduced) == 1 else ''})")
    return "\n".join(lines) + "\n"


def cache_dir() -> Path:
    env = os.environ.get("NONHOLONOMIC_ENVS_KERNEL_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "nonholonomic-envs" / "kernels"


_MODULES: dict[str, ModuleType] = {}


def load_module(stem: str, source: str, requires: Iterable[str] = ()) -> ModuleType:
    """Import the kernel module with this source (written to the cache directory if new).

    The module name and file name carry the source's hash, so two models never share a file
    and an edited template never meets a stale compiled cache."""
    digest = hashlib.sha256(source.encode()).hexdigest()[:20]
    modname = f"_nhk_{stem}_{digest}"
    mod = _MODULES.get(modname)
    if mod is not None:
        return mod
    directory = cache_dir()
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / f"{modname}.py"
    if not path.exists() or path.read_text() != source:
        fd, tmp = tempfile.mkstemp(dir=directory, suffix=".tmp")
        with os.fdopen(fd, "w") as fh:
            fh.write(source)
        os.replace(tmp, path)
    spec = importlib.util.spec_from_file_location(modname, path)
    if spec is None or spec.loader is None:  # pragma: no cover - importlib always gives one for a .py file
        raise ImportError(f"cannot import the generated kernel module {path}")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[modname] = mod  # numba resolves the module of cached functions by name
    spec.loader.exec_module(mod)
    _MODULES[modname] = mod
    return mod
