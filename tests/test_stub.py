"""``python/lfd/_core.pyi`` describes the compiled module ``lfd._core``: same names, same parameters.

The stub is hand-written; these tests read it with :mod:`ast` and compare it with the imported
extension module, so that a change to the bindings without the stub (or the reverse) fails here with
the list of what differs:

- every public name of the module is in the stub and every name of the stub is in the module;
- functions: parameter names, order, kind (positional / keyword-only / ``*args``) and which have a
  default match the runtime ``__text_signature__``;
- classes: the same public members; methods (and static methods) in the stub are methods at run time
  with the same parameters, attributes / properties in the stub are data descriptors at run time;
  the constructor (``__init__`` / ``__new__`` in the stub) matches the class's text signature, and a
  class without one has no constructor in the stub;
- exception classes derive from the same bases.

The package must also ship the stub and ``py.typed`` (PEP 561) next to the compiled module.
"""

from __future__ import annotations

import ast
import builtins
import pathlib
import re
import types

import pytest

import lfd
from lfd import _core

ROOT = pathlib.Path(__file__).resolve().parents[1]
SOURCE_STUB = ROOT / "python" / "lfd" / "_core.pyi"
INSTALLED = pathlib.Path(lfd.__file__).resolve().parent
# The source tree's stub when the tests run from a checkout (the one a developer edits), else the
# installed one.
STUB = SOURCE_STUB if SOURCE_STUB.is_file() else INSTALLED / "_core.pyi"

# Names a pyo3 module always has that the stub need not list.
MODULE_DUNDERS_CHECKED = {"__version__"}


def _public(name: str) -> bool:
    return not name.startswith("_")


def _stub_tree() -> ast.Module:
    return ast.parse(STUB.read_text(encoding="utf-8"), filename=str(STUB))


def _stub_module_names(tree: ast.Module) -> dict[str, ast.AST]:
    out: dict[str, ast.AST] = {}
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            out[node.name] = node
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            out[node.target.id] = node
        elif isinstance(node, ast.Assign):
            for t in node.targets:
                if isinstance(t, ast.Name):
                    out[t.id] = node
    return out


def _runtime_module_names() -> set[str]:
    names = {n for n in dir(_core) if _public(n)}
    return names | {n for n in MODULE_DUNDERS_CHECKED if hasattr(_core, n)}


# A parameter as (name, kind, has_default); kinds as inspect's names.
def _stub_params(fn: ast.FunctionDef, drop_first: bool) -> list[tuple[str, str, bool]]:
    a = fn.args
    positional = list(a.posonlyargs) + list(a.args)
    n_default = len(a.defaults)
    out = []
    for i, arg in enumerate(positional):
        kind = "POSITIONAL_ONLY" if i < len(a.posonlyargs) else "POSITIONAL_OR_KEYWORD"
        out.append((arg.arg, kind, i >= len(positional) - n_default))
    if a.vararg is not None:
        out.append((a.vararg.arg, "VAR_POSITIONAL", False))
    for arg, default in zip(a.kwonlyargs, a.kw_defaults):
        out.append((arg.arg, "KEYWORD_ONLY", default is not None))
    if a.kwarg is not None:
        out.append((a.kwarg.arg, "VAR_KEYWORD", False))
    if drop_first and out:
        out = out[1:]
    return out


def _runtime_params(obj) -> list[tuple[str, str, bool]] | None:
    """The parameters of ``obj`` from its ``__text_signature__`` (None if it has none), parsed like the
    stub's (a method's leading ``$self`` / ``$type`` dropped)."""
    text = getattr(obj, "__text_signature__", None)
    if text is None:
        return None
    text = re.sub(r"^\(\$\w+(, )?", "(", text)
    text = re.sub(r"^\(/(, )?", "(", text)  # a leading `/` only closed the dropped `$self`
    fn = ast.parse(f"def f{text}: pass").body[0]
    return _stub_params(fn, drop_first=False)


def _fmt(params: list[tuple[str, str, bool]]) -> str:
    marks = {"VAR_POSITIONAL": "*", "VAR_KEYWORD": "**"}
    parts = []
    kw_marked = False
    for name, kind, default in params:
        if kind == "KEYWORD_ONLY" and not kw_marked:
            parts.append("*")
            kw_marked = True
        parts.append(marks.get(kind, "") + name + ("=..." if default else ""))
    return "(" + ", ".join(parts) + ")"


def _compare_params(where: str, stub, runtime) -> list[str]:
    if runtime is None:
        return []  # no text signature at run time: nothing to compare against
    if stub != runtime:
        return [f"{where}: stub {_fmt(stub)} != runtime {_fmt(runtime)}"]
    return []


def _is_static(fn: ast.FunctionDef) -> bool:
    return any(isinstance(d, ast.Name) and d.id in ("staticmethod", "classmethod") for d in fn.decorator_list)


def _is_property(fn: ast.FunctionDef) -> bool:
    return any(
        (isinstance(d, ast.Name) and d.id == "property")
        or (isinstance(d, ast.Attribute) and d.attr in ("setter", "getter", "deleter"))
        for d in fn.decorator_list
    )


def _stub_class_members(cls: ast.ClassDef) -> dict[str, ast.AST]:
    out: dict[str, ast.AST] = {}
    for node in cls.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            out.setdefault(node.name, node)
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            out[node.target.id] = node
        elif isinstance(node, ast.Assign):
            for t in node.targets:
                if isinstance(t, ast.Name):
                    out[t.id] = node
    return out


def _runtime_class_members(cls: type) -> dict[str, object]:
    return {n: v for n, v in vars(cls).items() if _public(n)}


def test_stub_and_py_typed_are_installed():
    missing = [f for f in ("_core.pyi", "py.typed", "__init__.py") if not (INSTALLED / f).is_file()]
    assert not missing, f"the installed package {INSTALLED} lacks {missing}"


def test_stub_parses():
    _stub_tree()


def test_module_names_match_stub():
    stub = set(_stub_module_names(_stub_tree()))
    runtime = _runtime_module_names()
    private_in_stub = {n for n in stub if not _public(n) and n not in MODULE_DUNDERS_CHECKED}
    # typing helpers imported in the stub are not module members
    missing = sorted(runtime - stub)
    extra = sorted(stub - runtime - private_in_stub)
    msg = []
    if missing:
        msg.append("in lfd._core but missing from _core.pyi: " + ", ".join(missing))
    if extra:
        msg.append("in _core.pyi but not in lfd._core: " + ", ".join(extra))
    assert not msg, "\n".join(msg)


def test_function_signatures_match_stub():
    stub = _stub_module_names(_stub_tree())
    problems = []
    for name, node in sorted(stub.items()):
        if not isinstance(node, ast.FunctionDef) or not hasattr(_core, name):
            continue
        obj = getattr(_core, name)
        if not callable(obj) or isinstance(obj, type):
            problems.append(f"{name}: a function in the stub, a {type(obj).__name__} at run time")
            continue
        problems += _compare_params(f"{name}", _stub_params(node, drop_first=False), _runtime_params(obj))
    # a function with no text signature cannot be checked: say so rather than pass silently
    unchecked = sorted(
        n
        for n, node in stub.items()
        if isinstance(node, ast.FunctionDef)
        and hasattr(_core, n)
        and _runtime_params(getattr(_core, n)) is None
    )
    assert not unchecked, f"no __text_signature__ at run time for: {', '.join(unchecked)}"
    assert not problems, "parameters differ between _core.pyi and lfd._core:\n" + "\n".join(problems)


def test_classes_match_stub():
    stub = _stub_module_names(_stub_tree())
    problems = []
    for name, node in sorted(stub.items()):
        if not isinstance(node, ast.ClassDef) or not hasattr(_core, name):
            continue
        cls = getattr(_core, name)
        if not isinstance(cls, type):
            problems.append(f"{name}: a class in the stub, a {type(cls).__name__} at run time")
            continue
        # bases (exceptions): same names, in order
        # (compared as objects: a stub base names a class of the module or a builtin)
        stub_bases = [ast.unparse(b) for b in node.bases]
        resolved = [getattr(_core, b, getattr(builtins, b, None)) for b in stub_bases]
        runtime_bases = [b for b in cls.__bases__ if b is not object]
        if resolved != runtime_bases:
            problems.append(f"{name}: bases in stub {stub_bases} != runtime {runtime_bases}")
        if issubclass(cls, BaseException):
            continue  # exception classes: no members of their own to compare
        members = _stub_class_members(node)
        ctor = members.pop("__init__", None) or members.pop("__new__", None)
        members = {n: v for n, v in members.items() if _public(n)}
        runtime = _runtime_class_members(cls)
        missing = sorted(set(runtime) - set(members))
        extra = sorted(set(members) - set(runtime))
        if missing:
            problems.append(f"{name}: members at run time missing from the stub: {', '.join(missing)}")
        if extra:
            problems.append(f"{name}: members in the stub not at run time: {', '.join(extra)}")
        # constructor
        runtime_ctor = _runtime_params(cls)
        if ctor is None and runtime_ctor is not None:
            problems.append(f"{name}: has a constructor {_fmt(runtime_ctor)} at run time, none in the stub")
        elif ctor is not None and runtime_ctor is None:
            problems.append(f"{name}: the stub declares a constructor, the class has none at run time")
        elif ctor is not None:
            problems += _compare_params(f"{name}.{ctor.name}", _stub_params(ctor, True), runtime_ctor)
        # members: kind and parameters
        for m in sorted(set(members) & set(runtime)):
            snode, rval = members[m], runtime[m]
            is_method_rt = isinstance(
                rval, (types.MethodDescriptorType, staticmethod, classmethod, types.BuiltinFunctionType)
            )
            is_method_stub = isinstance(snode, ast.FunctionDef) and not _is_property(snode)
            if is_method_rt != is_method_stub:
                kinds = ("a method", "an attribute/property")
                rt_kind, stub_kind = (kinds if is_method_rt else kinds[::-1])
                problems.append(f"{name}.{m}: {rt_kind} at run time, {stub_kind} in the stub")
                continue
            if is_method_stub:
                static_stub = _is_static(snode)
                static_rt = isinstance(rval, (staticmethod, classmethod))
                if static_stub != static_rt:
                    problems.append(
                        f"{name}.{m}: {'static' if static_rt else 'instance'} method at run time, "
                        f"{'static' if static_stub else 'instance'} in the stub"
                    )
                    continue
                stub_params = _stub_params(snode, drop_first=not static_stub)
                problems += _compare_params(f"{name}.{m}", stub_params, _runtime_params(getattr(cls, m)))
    assert not problems, "classes differ between _core.pyi and lfd._core:\n" + "\n".join(problems)


@pytest.mark.parametrize(
    "stub, runtime, differs",
    [
        ("def f(a, b=1): ...", "(a, b=1)", False),
        ("def f(a, b): ...", "(a, b=1)", True),
        ("def f(a, *, b): ...", "(a, b)", True),
        ("def f(a, c): ...", "(a, b)", True),
        ("def f(self, a): ...", "($self, a)", True),  # module-level: `self` is a parameter
        ("def f(a, b=None): ...", "($self, a, b=None)", False),
    ],
)
def test_the_comparison_sees_differences(stub, runtime, differs):
    """The checker itself: a renamed parameter, a missing default or a keyword-only change is reported."""
    fn = ast.parse(stub).body[0]
    rt = _runtime_params(types.SimpleNamespace(__text_signature__=runtime))
    assert bool(_compare_params("f", _stub_params(fn, False), rt)) is differs
