"""The URScript compiler's expressions: each node to a closure of the frame.

Every expression becomes a plain Python function of the *frame* (the variables of one
call). A call that can take physical time (a user function, ``sleep``, a motion, a
socket read) cannot run inside a plain function, so it is hoisted into the expression's
*prelude*: a list of generator functions that run first and leave their results in
``frame.temps``. Names resolve by the manual's scoping rules (``tools.fakeur.compiler``
describes them); built-in calls are bound to their implementation at compile time.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from tools.fakeur import values
from tools.fakeur.arm import ArmError
from tools.fakeur.errors import ScriptRuntimeError, ValueProblem
from tools.fakeur.runtime import Frame, UserFunction, _Return
from tools.fakeur.values import Pose
from urscript import nodes
from urscript.signatures import BUILTINS, REQUIRED

#: Deepest user-function nesting [calls]: the manual does not document recursion; this
#: turns runaway recursion into a script error instead of a Python one.
MAX_CALL_DEPTH = 200


@dataclass(frozen=True, slots=True)
class Scope:
    """What the compiler knows about names in the body being compiled."""

    first_level: bool
    local_names: frozenset[str]
    global_names: frozenset[str]
    functions: tuple[dict[str, UserFunction], ...]

    def function(self, name: str) -> UserFunction | None:
        """The user function ``name`` visible here (the innermost body's first), or None."""
        for table in reversed(self.functions):
            if name in table:
                return table[name]
        return None


_BINARY = {
    "+": values.add,
    "-": values.sub,
    "*": values.mul,
    "/": values.div,
    "%": values.mod,
    "<": values.less,
    ">": values.greater,
    "<=": values.less_equal,
    ">=": values.greater_equal,
}

_MISSING = object()


def _located(node: nodes.Node, module: nodes.Module, message: str) -> ScriptRuntimeError:
    path, line, source = module.locate(node.line)  # the included file, if it came from one
    return ScriptRuntimeError(message, path, line, node.col, source)


#: The failures a built-in raises on purpose for a script's bad values or a move the arm
#: refuses; they become script errors at the call. Anything else a built-in raises is a
#: bug in it and propagates out of the interpreter, so that the tests fail on it.
_BUILTIN_FAILURES = (ValueProblem, ArmError)


class ExpressionCompiler:
    """Compiles the expressions of one program for the interpreter ``rt`` it will run on
    (``Compiler`` adds the statements).

    ``implementations`` maps each built-in's name to its implementation (see
    ``tools.fakeur.builtins``); a call is bound to it at compile time.
    """

    def __init__(self, module: nodes.Module, rt, implementations: Mapping[str, Callable]) -> None:
        self.module = module
        self.rt = rt
        self.globals: dict[str, Any] = rt.globals
        self.overrides: Mapping[str, Any] = rt.overrides
        self.implementations = implementations
        #: First-level names whose first assignment has stored its override.
        self._overrides_applied: set[str] = set()
        self._slot = 0

    def new_slot(self) -> int:
        """A fresh key for ``Frame.temps``."""
        self._slot += 1
        return self._slot

    def _error(self, node: nodes.Node, message: str) -> ScriptRuntimeError:
        return _located(node, self.module, message)

    # expressions: each returns (prelude, function of the frame)
    def _expr(self, node: nodes.Expr, scope: Scope) -> tuple[list, Callable]:
        method = getattr(self, f"_expr_{type(node).__name__}")
        return method(node, scope)

    def _expr_Number(self, node, scope):
        value = node.value
        return [], lambda f: value

    _expr_String = _expr_Bool = _expr_Number

    def _expr_NoneLit(self, node, scope):
        return [], lambda f: None

    def _expr_StructLit(self, node: nodes.StructLit, scope: Scope):
        pre, fns = self._exprs(tuple(k.value for k in node.fields), scope)
        names = tuple(k.name for k in node.fields)
        fns_t = tuple(fns)
        Struct = values.Struct
        return pre, lambda f: Struct(dict(zip(names, [v(f) for v in fns_t], strict=True)))

    def _expr_Member(self, node: nodes.Member, scope: Scope):
        pre, target = self._expr(node.target, scope)
        name = node.name
        error = self._error

        def member(f):
            value = target(f)
            if type(value) is not values.Struct:
                raise error(node, f"`.{name}` needs a struct, not {values.type_name(value)}")
            try:
                return value.field(name)
            except ValueProblem as problem:
                raise error(node, str(problem)) from None

        return pre, member

    def _expr_MethodCall(self, node: nodes.MethodCall, scope: Scope):
        """``obj.method(args)``: the object's ``call_method(name, args)`` answers it
        (an XML-RPC proxy), raising a ValueProblem when the call fails; any other value
        has no methods."""
        if node.keywords:
            raise self._error(node.keywords[0], f"`.{node.method}(...)` takes no name=value")
        pre, target = self._expr(node.target, scope)
        apre, args = self._exprs(node.args, scope)
        args_t = tuple(args)
        method = node.method
        error = self._error

        def method_call(f):
            obj = target(f)
            call_method = getattr(obj, "call_method", None)
            if call_method is None:
                raise error(node, f"`.{method}(...)`: {values.type_name(obj)} has no methods")
            try:
                return call_method(method, [a(f) for a in args_t])
            except _BUILTIN_FAILURES as problem:
                raise error(node, f"{method}: {problem}") from None

        return pre + apre, method_call

    def _expr_Name(self, node: nodes.Name, scope: Scope):
        name = node.name
        g = self.globals
        error = self._error

        if scope.first_level or name in scope.global_names:

            def read_global(f):
                try:
                    return g[name]
                except KeyError:
                    raise error(node, f"variable `{name}` is used before it is set") from None

            return [], read_global
        if name in scope.local_names:

            def read_local(f):
                try:
                    return f.locals[name]
                except KeyError:
                    raise error(node, f"variable `{name}` is used before it is set") from None

            return [], read_local

        def read_free(f):
            value = g.get(name, _MISSING)
            if value is _MISSING:
                value = f.locals.get(name, _MISSING)
                if value is _MISSING:
                    raise error(node, f"variable `{name}` is used before it is set")
            return value

        return [], read_free

    def _exprs(self, items, scope) -> tuple[list, list[Callable]]:
        pre: list = []
        fns = []
        for item in items:
            p, fn = self._expr(item, scope)
            pre.extend(p)
            fns.append(fn)
        return pre, fns

    def _expr_ListLit(self, node: nodes.ListLit, scope: Scope):
        pre, fns = self._exprs(node.items, scope)
        fns = tuple(fns)
        return pre, lambda f: [fn(f) for fn in fns]

    def _expr_PoseLit(self, node: nodes.PoseLit, scope: Scope):
        pre, fns = self._exprs(node.items, scope)
        fns = tuple(fns)
        error = self._error

        def pose(f):
            try:
                return Pose(values.as_number(fn(f), "a pose element") for fn in fns)
            except ValueProblem as problem:
                raise error(node, str(problem)) from None

        return pre, pose

    def _expr_Index(self, node: nodes.Index, scope: Scope):
        pre, target = self._expr(node.target, scope)
        pre2, position = self._expr(node.index, scope)
        error = self._error
        index = values.index

        def read(f):
            try:
                return index(target(f), position(f))
            except ValueProblem as problem:
                raise error(node, str(problem)) from None

        return pre + pre2, read

    def _expr_Unary(self, node: nodes.Unary, scope: Scope):
        pre, operand = self._expr(node.operand, scope)
        error = self._error
        if node.op == "not":

            def negate(f):
                value = operand(f)
                if value is True:
                    return False
                if value is False:
                    return True
                raise error(node, f"`not` needs a bool, not {values.type_name(value)}")

            return pre, negate
        neg = values.neg

        def minus(f):
            try:
                return neg(operand(f))
            except ValueProblem as problem:
                raise error(node, str(problem)) from None

        return pre, minus

    def _expr_Binary(self, node: nodes.Binary, scope: Scope):
        op = node.op
        if op in ("and", "or", "xor"):
            return self._logical(node, scope)
        lpre, left = self._expr(node.left, scope)
        rpre, right = self._expr(node.right, scope)
        error = self._error
        if op in ("==", "!="):
            equal = values.equal
            if op == "==":
                return lpre + rpre, lambda f: equal(left(f), right(f))
            return lpre + rpre, lambda f: not equal(left(f), right(f))
        function = _BINARY[op]

        def binary(f):
            try:
                return function(left(f), right(f))
            except ValueProblem as problem:
                raise error(node, str(problem)) from None

        return lpre + rpre, binary

    def _logical(self, node: nodes.Binary, scope: Scope):
        op = node.op
        lpre, left = self._expr(node.left, scope)
        rpre, right = self._expr(node.right, scope)
        error = self._error

        def check(value):
            if value is True or value is False:
                return value
            raise error(node, f"`{op}` needs bools, not {values.type_name(value)}")

        if op == "xor":
            return lpre + rpre, lambda f: check(left(f)) is not check(right(f))
        short = op == "or"  # the left value that decides the result alone
        if not rpre:
            if short:
                return lpre, lambda f: check(left(f)) or check(right(f))
            return lpre, lambda f: check(left(f)) and check(right(f))
        # The right side calls a function: run it only when needed (short-circuit).
        slot = self.new_slot()

        def logical(f):
            for p in lpre:
                yield from p(f)
            value = check(left(f))
            if value is not short:
                for p in rpre:
                    yield from p(f)
                value = check(right(f))
            f.temps[slot] = value

        return [logical], lambda f: f.temps[slot]

    def _expr_Run(self, node: nodes.Run, scope: Scope):
        target = scope.function(node.thread)
        if target is None or target.kind != "thread":
            raise self._error(node, f"unknown thread `{node.thread}`")
        spawn = self.rt.spawn
        return [], lambda f: spawn(target, f.thread)

    def _bind(self, node: nodes.Call, names: tuple[str, ...], defaults: list, scope: Scope):
        """Argument functions in parameter order: positional, keyword or default."""
        pre: list = []
        given: dict[str, Callable] = {}
        if len(node.args) > len(names):
            raise self._error(
                node, f"`{node.func}` takes at most {len(names)} arguments, {len(node.args)} given"
            )
        for name, arg in zip(names, node.args, strict=False):
            p, fn = self._expr(arg, scope)
            pre.extend(p)
            given[name] = fn
        for keyword in node.keywords:
            if keyword.name not in names:
                raise self._error(keyword, f"`{node.func}` has no parameter `{keyword.name}`")
            if keyword.name in given:
                raise self._error(keyword, f"`{node.func}` got `{keyword.name}` twice")
            p, fn = self._expr(keyword.value, scope)
            pre.extend(p)
            given[keyword.name] = fn
        fns = []
        for name, default in zip(names, defaults, strict=True):
            if name in given:
                fns.append(given[name])
            elif default is _MISSING:
                raise self._error(node, f"`{node.func}` is missing the argument `{name}`")
            else:
                fns.append(default)
        return pre, fns

    def _expr_Call(self, node: nodes.Call, scope: Scope):
        user = scope.function(node.func)
        if user is not None:
            return self._user_call(node, user, scope)
        signature = BUILTINS.get(node.func)
        if signature is None:
            raise self._error(node, f"unknown function `{node.func}`")
        defaults = []
        for param in signature.params:
            if param.default is REQUIRED:
                defaults.append(_MISSING)
            else:
                constant = param.default
                defaults.append(lambda f, c=constant: c)
        pre, fns = self._bind(node, tuple(p.name for p in signature.params), defaults, scope)
        impl = self.implementations[node.func]
        error = self._error
        rt = self.rt
        name = node.func
        if not inspect.isgeneratorfunction(impl):
            if len(fns) == 0:

                def call(f):
                    try:
                        return impl(rt, f.thread)
                    except _BUILTIN_FAILURES as problem:
                        raise error(node, f"{name}: {problem}") from None

            elif len(fns) == 1:
                (a0,) = fns

                def call(f):
                    try:
                        return impl(rt, f.thread, a0(f))
                    except _BUILTIN_FAILURES as problem:
                        raise error(node, f"{name}: {problem}") from None

            elif len(fns) == 2:
                a0, a1 = fns

                def call(f):
                    try:
                        return impl(rt, f.thread, a0(f), a1(f))
                    except _BUILTIN_FAILURES as problem:
                        raise error(node, f"{name}: {problem}") from None

            else:
                fns_t = tuple(fns)

                def call(f):
                    try:
                        return impl(rt, f.thread, *[fn(f) for fn in fns_t])
                    except _BUILTIN_FAILURES as problem:
                        raise error(node, f"{name}: {problem}") from None

            return pre, call
        slot = self.new_slot()
        fns_t = tuple(fns)

        def blocking_call(f):
            args = [fn(f) for fn in fns_t]
            try:
                f.temps[slot] = yield from impl(rt, f.thread, *args)
            except _BUILTIN_FAILURES as problem:
                raise error(node, f"{name}: {problem}") from None

        return [*pre, blocking_call], lambda f: f.temps[slot]

    def _user_call(self, node: nodes.Call, user: UserFunction, scope: Scope):
        if user.kind == "thread":
            raise self._error(node, f"`{node.func}` is a thread: start it with `run {node.func}()`")
        defaults = [_MISSING if d is None else d for d in user.defaults]
        pre, fns = self._bind(node, user.param_names, defaults, scope)
        names = user.param_names
        fns_t = tuple(fns)
        slot = self.new_slot()
        error = self._error

        def call_user(f):
            if f.depth >= MAX_CALL_DEPTH:
                raise error(node, f"call stack too deep ({MAX_CALL_DEPTH} nested calls)")
            callee = Frame(
                dict(zip(names, [fn(f) for fn in fns_t], strict=True)), f.thread, f.depth + 1
            )
            is_gen, body = user.code
            signal = (yield from body(callee)) if is_gen else body(callee)
            f.temps[slot] = signal.value if type(signal) is _Return else None

        return [*pre, call_user], lambda f: f.temps[slot]
