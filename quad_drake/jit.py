"""Compiled kernels: numba for the scalar loops of the hot evaluations (issue 21, docs/decisions.md).

A kernel is a plain Python function over arrays, written in scalar arithmetic (one pass over
the points); :func:`compiled` gives it back compiled by numba on its first call, in each process,
with numpy's error model (a division by zero gives inf, as in numpy, instead of raising). The
machine code is cached in the user's cache folder (``$XDG_CACHE_HOME`` or ``~/.cache``, then
``quad_drake/numba``; ``NUMBA_CACHE_DIR`` when set), never beside the installed package, so a
process after the first loads it instead of compiling. The plain function stays callable as it
is, e.g. on arrays of Drake AutoDiffXd scalars. A kernel may call other compiled kernels by the
names it sees them under: they are compiled into it (one call from Python for a whole chain).
"""

from __future__ import annotations

import hashlib
import importlib.util
import marshal
import math
import os
import sys
import tempfile
import types
from functools import cache


def _cache_dir() -> str:
    """Where the compiled kernels are kept (``NUMBA_CACHE_DIR`` takes precedence)."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "quad_drake", "numba")


def compiled(kernel, fused_multiply_add: bool = False):
    """``kernel`` compiled on its first call (the compiled function is kept per process). The
    compiled kernels it calls (globals it names that this function returned) are compiled into
    it; its cache then lives in a folder named by their code, since numba's cache is keyed on the
    caller's file alone and would keep a caller of a changed kernel. ``fused_multiply_add``: its
    ``a * b + c`` may be one rounding (LLVM's contraction), as the BLAS computes a matrix product
    (so a product summed in the BLAS's order gives numpy's ``@`` bit for bit on this machine)."""

    @cache
    def build():
        import numba
        from numba.core import config

        callees = _callees(kernel)
        target = kernel
        if callees:
            namespace = dict(kernel.__globals__)
            namespace.update({name: callee.dispatcher() for name, callee in callees.items()})
            target = types.FunctionType(kernel.__code__, namespace, kernel.__name__, kernel.__defaults__,
                                        kernel.__closure__)
            target.__qualname__, target.__module__ = kernel.__qualname__, kernel.__module__
        own = config.CACHE_DIR  # the cache folder is chosen when the dispatcher is made
        config.CACHE_DIR = own or _cache_dir()
        if callees:
            config.CACHE_DIR = os.path.join(config.CACHE_DIR, "calls", _digest(callees))
        try:
            fastmath = {"contract"} if fused_multiply_add else False
            return numba.njit(cache=True, error_model="numpy", fastmath=fastmath)(target)
        finally:
            config.CACHE_DIR = own

    target = None

    def call(*args):
        nonlocal target
        if target is None:
            target = build()
        return target(*args)

    call.__doc__, call.__name__ = kernel.__doc__, kernel.__name__
    call.kernel, call.dispatcher = kernel, build
    return call


def _callees(kernel) -> dict:
    """The compiled kernels (:func:`compiled`'s) that ``kernel`` names, by the names it uses."""
    found = {name: kernel.__globals__.get(name) for name in kernel.__code__.co_names}
    return {name: f for name, f in found.items() if callable(getattr(f, "dispatcher", None))}


def _digest(callees: dict) -> str:
    """A digest of the code of ``callees`` and of the kernels they call, recursively."""
    h = hashlib.sha256()
    for name in sorted(callees):
        kernel = callees[name].kernel
        h.update(name.encode() + marshal.dumps(kernel.__code__))
        h.update(_digest(_callees(kernel)).encode())
    return h.hexdigest()[:16]


_COMPARISONS = {"gt": ">", "lt": "<", "ge": ">=", "le": "<=", "eq": "==", "ne": "!="}
_FUNCTIONS = {"sin": "math.sin", "cos": "math.cos", "tan": "math.tan", "asin": "math.asin", "acos": "math.acos",
              "atan": "math.atan", "atan2": "math.atan2", "sinh": "math.sinh", "cosh": "math.cosh",
              "tanh": "math.tanh", "exp": "math.exp", "log": "math.log", "sqrt": "math.sqrt", "abs": "abs",
              "max": "max", "min": "min", "ceil": "math.ceil", "floor": "math.floor"}
"""Drake symbolic functions (by ``Unapply``'s name) and the Python that computes each on floats."""


class _Emitter:
    """Straight-line Python for Drake symbolic expressions: one temporary per distinct
    subexpression (keyed on its code over its operands' temporaries), so shared parts are computed once."""

    def __init__(self, arguments):
        self.names = {}
        for i, variables in enumerate(arguments):
            for j, v in enumerate(variables):
                self.names[v.get_id()] = f"a{i}[{j}]"
        self.lines: list[str] = []
        self._temporaries: dict[str, str] = {}

    def value(self, e) -> str:
        from pydrake.symbolic import Expression, Formula, Variable

        if isinstance(e, Variable):
            e = Expression(e)
        if not isinstance(e, (Expression, Formula)):
            return self._leaf(float(e))
        function, args = e.Unapply()
        if function.__name__ == "Expression":  # a constant or a variable: used in place
            return self._leaf(args[0])
        code = self._code(function.__name__, [self.value(a) for a in args])
        if code not in self._temporaries:
            self._temporaries[code] = f"t{len(self.lines)}"
            self.lines.append(f"    {self._temporaries[code]} = {code}")
        return self._temporaries[code]

    def _leaf(self, leaf) -> str:
        from pydrake.symbolic import Variable

        if isinstance(leaf, Variable):
            if leaf.get_id() not in self.names:
                raise ValueError(f"expression kernel: variable {leaf.get_name()!r} is not an argument")
            return self.names[leaf.get_id()]
        if not math.isfinite(leaf):
            return f"float('{float(leaf)}')"
        return repr(float(leaf)) if math.copysign(1.0, leaf) > 0 else f"({float(leaf)!r})"

    @staticmethod
    def _code(kind: str, values: list[str]) -> str:
        if kind == "_reduce_add":
            return " + ".join(values)
        if kind == "_reduce_mul":
            return " * ".join(values)
        if kind == "truediv":
            return f"{values[0]} / {values[1]}"
        if kind == "pow":
            return f"{values[0]} * {values[0]}" if values[1] == "2.0" else f"{values[0]} ** {values[1]}"
        if kind == "if_then_else":
            return f"{values[1]} if {values[0]} else {values[2]}"
        if kind in _COMPARISONS:
            return f"{values[0]} {_COMPARISONS[kind]} {values[1]}"
        if kind in _FUNCTIONS:
            return f"{_FUNCTIONS[kind]}({', '.join(values)})"
        raise ValueError(f"expression kernel: no float form for Drake's {kind!r}")


def kernel_source(name: str, arguments, expressions) -> str:
    """The source of ``name(out, a0, a1, ...)``, which writes ``expressions`` (Drake symbolic, of
    the variables in the vectors ``arguments``) at floats into ``out``."""
    emitter = _Emitter(arguments)
    results = [emitter.value(e) for e in expressions]
    body = emitter.lines + [f"    out[{k}] = {r}" for k, r in enumerate(results)]
    signature = ", ".join(["out", *(f"a{i}" for i in range(len(arguments)))])
    return "\n".join(["import math", "", "", f"def {name}({signature}):", *body, ""])


def expression_kernel(name: str, arguments, expressions):
    """``expressions`` (Drake symbolic) of the variable vectors ``arguments`` as a compiled
    ``kernel(out, a0, a1, ...)`` on float arrays: Drake's expressions written out as straight-line
    Python (:func:`kernel_source`) and compiled by numba (:func:`compiled`), so a system evaluates
    the very equations its symbolic form holds at machine speed. The source is kept in the cache
    folder under its content's digest (numba's cache is keyed on the file), or, where that cannot
    be written, compiled in memory each process."""
    source = kernel_source(name, arguments, expressions)
    digest = hashlib.sha256(source.encode()).hexdigest()[:16]
    folder = os.path.join(os.environ.get("NUMBA_CACHE_DIR") or _cache_dir(), "kernels")
    path = os.path.join(folder, f"{name}_{digest}.py")
    try:
        _write_once(path, source)
        spec = importlib.util.spec_from_file_location(f"quad_drake_kernel_{name}_{digest}", path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = module  # numba's cache finds a kernel's module by its name
        spec.loader.exec_module(module)
        return compiled(getattr(module, name))
    except OSError:
        namespace: dict = {}
        exec(compile(source, f"<kernel {name}>", "exec"), namespace)  # noqa: S102 (our own generated source)
        return _compiled_in_memory(namespace[name])


def _write_once(path: str, source: str) -> None:
    """``source`` at ``path``, written whole (a temporary file renamed into place) unless the file
    there already holds it: rewriting an unchanged file would change its time, which numba's
    cache index is keyed on."""
    try:
        with open(path, encoding="utf-8") as handle:
            if handle.read() == source:
                return
    except FileNotFoundError:
        pass
    os.makedirs(os.path.dirname(path), exist_ok=True)
    fd, temporary = tempfile.mkstemp(dir=os.path.dirname(path), suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            handle.write(source)
        os.replace(temporary, path)
    except BaseException:
        os.unlink(temporary)
        raise


def _compiled_in_memory(kernel):
    import numba

    return numba.njit(cache=False, error_model="numpy")(kernel)
