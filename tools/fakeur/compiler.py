"""The URScript compiler: the syntax tree to closures of the frame.

Compilation turns every expression into a plain Python function of the *frame* (the
variables of one call), and a call that can take physical time into the expression's
*prelude* (``tools.fakeur.expressions``). Statements are plain functions when nothing
in them takes time, generators otherwise; a URScript thread is one generator stack, and
what it yields is in ``tools.fakeur.runtime``.

Scoping is the manual's: every variable at the first level of the program is global; in
a function, ``local`` and parameters are local, ``global`` is global, and a variable with
no qualifier is global if a global of that name exists, else local (decided on each
access, as the manual words it). ``local``/``global`` apply to the whole function body
(the manual's "for the rest of the function" is read statically). Functions see no
enclosing function's locals (no closures). ``def`` and ``thread`` names are visible in
the whole body that contains them.

The closures run against the interpreter they were compiled for (``rt``): its globals,
its scheduler (``spawn``, ``kill``, the critical section) and its budgets.
"""

from __future__ import annotations

from collections.abc import Callable

from tools.fakeur import values
from tools.fakeur.errors import ValueProblem
from tools.fakeur.expressions import ExpressionCompiler, Scope
from tools.fakeur.runtime import (
    BREAK,
    CONTINUE,
    PREEMPT,
    ScriptThread,
    UserFunction,
    _Halt,
    _Return,
)
from urscript import nodes
from urscript.linter import assignments, definitions, first_level


class Compiler(ExpressionCompiler):
    """Compiles one program for the interpreter ``rt`` it will run on: its functions,
    blocks and statements (expressions: ``ExpressionCompiler``).
    """

    def compile_program(self) -> tuple[bool, Callable]:
        """The program's first-level body as (is_generator, function of the frame)."""
        module = self.module
        top = first_level(module)
        program_node = module.body[0] if top is not module.body else None
        table: dict[str, UserFunction] = {}
        for fn in definitions(module.body):
            if fn is not program_node:
                table[fn.name] = UserFunction(fn)
        for fn in definitions(top):
            table[fn.name] = UserFunction(fn)
        scope = Scope(True, frozenset(), frozenset(), (table,))
        self._compile_functions(table, scope)
        return self._block(top, scope)

    def _compile_functions(self, table: dict[str, UserFunction], outer: Scope) -> None:
        # Defaults first, for all: a body may call a function defined after it.
        globals_scope = Scope(True, frozenset(), frozenset(), outer.functions)
        for fn in table.values():
            for param in fn.node.params:
                if param.default is None:
                    fn.defaults.append(None)
                    continue
                pre, default = self._expr(param.default, globals_scope)
                if pre:
                    raise self._error(param.default, "a default value cannot call a function")
                fn.defaults.append(default)
        for fn in table.values():
            self._compile_function(fn, outer)

    def _compile_function(self, fn: UserFunction, outer: Scope) -> None:
        node = fn.node
        local_names = {p.name for p in node.params}
        global_names = set()
        for stmt in assignments(node.body):
            scope = getattr(stmt, "scope", None)
            if scope == "local":
                local_names.add(stmt.name)
            elif scope == "global":
                global_names.add(stmt.name)
        nested = {f.name: UserFunction(f) for f in definitions(node.body)}
        scope = Scope(
            False, frozenset(local_names), frozenset(global_names), (*outer.functions, nested)
        )
        self._compile_functions(nested, scope)
        fn.code = self._block(node.body, scope)

    # statements: each returns (is_generator, function of the frame) or None
    def _block(self, body, scope: Scope) -> tuple[bool, Callable]:
        compiled = [c for c in (self._stmt(s, scope) for s in body) if c is not None]
        if not compiled:
            return False, lambda f: None
        if len(compiled) == 1:
            return compiled[0]
        if not any(is_gen for is_gen, _ in compiled):
            plain = tuple(fn for _, fn in compiled)

            def block(f):
                for stmt in plain:
                    signal = stmt(f)
                    if signal is not None:
                        return signal
                return None

            return False, block
        items = tuple(compiled)

        def gen_block(f):
            for is_gen, stmt in items:
                signal = (yield from stmt(f)) if is_gen else stmt(f)
                if signal is not None:
                    return signal
            return None

        return True, gen_block

    @staticmethod
    def _with_prelude(pre: list, action: Callable) -> tuple[bool, Callable]:
        if not pre:
            return False, action
        pre_t = tuple(pre)

        def run(f):
            for p in pre_t:
                yield from p(f)
            return action(f)

        return True, run

    def _stmt(self, node: nodes.Stmt, scope: Scope):
        method = getattr(self, f"_stmt_{type(node).__name__}")
        return method(node, scope)

    def _store(self, name: str, scope: Scope, qualifier: str | None) -> Callable:
        """A function ``store(frame, value)`` that assigns ``name`` per the scoping rules."""
        g = self.globals
        if scope.first_level or qualifier == "global" or name in scope.global_names:

            def store_global(f, value):
                g[name] = value

            return store_global
        if qualifier == "local" or name in scope.local_names:

            def store_local(f, value):
                f.locals[name] = value

            return store_local

        def store_free(f, value):
            if name in g:
                g[name] = value
            else:
                f.locals[name] = value

        return store_free

    def _stmt_Assign(self, node: nodes.Assign, scope: Scope):
        pre, value = self._expr(node.value, scope)
        store = self._store(node.name, scope, node.scope)
        if scope.first_level and node.name in self.overrides:
            return self._with_prelude(pre, self._overridden_store(node.name, store, value))
        if not scope.first_level and node.scope is None and node.name not in scope.local_names:
            g = self.globals
            name = node.name

            def assign_free(f):
                if name in g:
                    g[name] = value(f)
                else:
                    f.locals[name] = value(f)

            return self._with_prelude(pre, assign_free)
        return self._with_prelude(pre, lambda f: store(f, value(f)))

    def _overridden_store(self, name: str, store: Callable, value: Callable) -> Callable:
        """The first assignment stores the override; later ones are the program's."""
        applied = self._overrides_applied

        def assign_override(f):
            if name not in applied:
                applied.add(name)
                value(f)  # evaluated all the same: its errors are the program's
                store(f, self.overrides[name])
            else:
                store(f, value(f))

        return assign_override

    def _stmt_Declare(self, node: nodes.Declare, scope: Scope):
        return None  # only changes how names resolve, which the compiler already knows

    def _stmt_FunctionDef(self, node: nodes.FunctionDef, scope: Scope):
        return None  # hoisted: compiled with the body that contains it

    def _stmt_IndexAssign(self, node: nodes.IndexAssign, scope: Scope):
        pre, indices = self._exprs(node.indices, scope)
        vpre, value = self._expr(node.value, scope)
        _, read = self._expr_Name(nodes.Name(node.line, node.col, node.name), scope)
        store = self._store(node.name, scope, None)
        error = self._error
        with_element = values.with_element
        indices_t = tuple(indices)

        def assign_element(f):
            positions = [i(f) for i in indices_t]
            new_value = value(f)
            try:
                store(f, with_element(read(f), positions, new_value))
            except ValueProblem as problem:
                raise error(node, str(problem)) from None

        return self._with_prelude(pre + vpre, assign_element)

    def _stmt_MemberAssign(self, node: nodes.MemberAssign, scope: Scope):
        vpre, value = self._expr(node.value, scope)
        _, read = self._expr_Name(nodes.Name(node.line, node.col, node.name), scope)
        store = self._store(node.name, scope, None)
        error = self._error
        path = list(node.fields)
        name = node.name

        def assign_field(f):
            new_value = value(f)
            old = read(f)
            if type(old) is not values.Struct:
                raise error(
                    node, f"`{name}.{path[0]}`: {name} is {values.type_name(old)}, not a struct"
                )
            try:
                store(f, old.with_field(path, new_value))
            except ValueProblem as problem:
                raise error(node, str(problem)) from None

        return self._with_prelude(vpre, assign_field)

    def _stmt_ExprStmt(self, node: nodes.ExprStmt, scope: Scope):
        pre, value = self._expr(node.expr, scope)

        def evaluate(f):
            value(f)

        return self._with_prelude(pre, evaluate)

    def _condition(self, node: nodes.Node, what: str) -> Callable:
        error = self._error

        def bad(value):
            return error(node, f"{what} must be a bool, not {values.type_name(value)}")

        return bad

    def _stmt_If(self, node: nodes.If, scope: Scope):
        branches = []
        any_gen = False
        for cond, body in node.branches:
            pre, test = self._expr(cond, scope)
            is_gen, run = self._block(body, scope)
            any_gen = any_gen or is_gen or bool(pre)
            bad = self._condition(cond, "an `if` condition")
            branches.append((tuple(pre), test, is_gen, run, bad))
        else_gen, orelse = self._block(node.orelse, scope)
        branches_t = tuple(branches)
        if not any_gen and not else_gen:
            simple = tuple((test, run, bad) for _, test, _, run, bad in branches_t)

            def if_plain(f):
                for test, run, bad in simple:
                    c = test(f)
                    if c is True:
                        return run(f)
                    if c is not False:
                        raise bad(c)
                return orelse(f)

            return False, if_plain

        def if_gen(f):
            for pre, test, is_gen, run, bad in branches_t:
                for p in pre:
                    yield from p(f)
                c = test(f)
                if c is True:
                    return (yield from run(f)) if is_gen else run(f)
                if c is not False:
                    raise bad(c)
            return (yield from orelse(f)) if else_gen else orelse(f)

        return True, if_gen

    def _stmt_While(self, node: nodes.While, scope: Scope):
        pre, test = self._expr(node.cond, scope)
        pre_t = tuple(pre)
        body_gen, body = self._block(node.body, scope)
        bad = self._condition(node.cond, "a `while` condition")
        error = self._error
        rt = self.rt

        def loop(f):
            th = f.thread
            while True:
                for p in pre_t:
                    yield from p(f)
                c = test(f)
                if c is not True:
                    if c is False:
                        return None
                    raise bad(c)
                signal = (yield from body(f)) if body_gen else body(f)
                if signal is not None:
                    if signal is BREAK:
                        return None
                    if signal is not CONTINUE:
                        return signal
                th.loop_count += 1
                if th.loop_count > rt.loop_budget:
                    th.busy_frames += 1
                    if th.busy_frames > rt.max_busy_frames:
                        raise error(
                            node,
                            "Lost communication with Controller: this loop ran "
                            f"{th.busy_frames} frames without sync(), sleep() or a move",
                        )
                    yield PREEMPT

        return True, loop

    def _stmt_Break(self, node, scope):
        return False, lambda f: BREAK

    def _stmt_Continue(self, node, scope):
        return False, lambda f: CONTINUE

    def _stmt_Return(self, node: nodes.Return, scope: Scope):
        if node.value is None:
            nothing = _Return(None)
            return False, lambda f: nothing
        pre, value = self._expr(node.value, scope)
        return self._with_prelude(pre, lambda f: _Return(value(f)))

    def _stmt_Halt(self, node, scope):
        def halt(f):
            raise _Halt

        return False, halt

    def _handle(self, node: nodes.Join | nodes.Kill, scope: Scope):
        pre, handle = self._expr(node.handle, scope)
        error = self._error
        keyword = "join" if isinstance(node, nodes.Join) else "kill"

        def thread_of(f) -> ScriptThread | None:
            value = handle(f)
            if type(value) is int and value == 0:
                # A handle that was never started: scripts initialise handles to 0 and
                # kill or join them unconditionally (ur_rtde's control script, the ROS
                # driver's external_control), as UR accepts.
                return None
            if type(value) is not ScriptThread:
                kind = values.type_name(value)
                raise error(node, f"`{keyword}` needs a thread handle, not {kind}")
            return value

        return pre, thread_of

    def _stmt_Join(self, node: nodes.Join, scope: Scope):
        pre, thread_of = self._handle(node, scope)
        pre_t = tuple(pre)
        error = self._error

        def join(f):
            for p in pre_t:
                yield from p(f)
            target = thread_of(f)
            if target is None:
                return
            if target.parent is not f.thread:
                raise error(
                    node, f"`join` of thread {target.name}, which this thread did not start"
                )
            while not target.finished:
                yield None

        return True, join

    def _stmt_Kill(self, node: nodes.Kill, scope: Scope):
        pre, thread_of = self._handle(node, scope)
        kill = self.rt.kill
        error = self._error

        def kill_stmt(f):
            target = thread_of(f)
            if target is None:
                return
            if target is f.thread:
                raise error(node, "a thread cannot kill itself")
            kill(target)

        return self._with_prelude(pre, kill_stmt)

    def _stmt_EnterCritical(self, node, scope):
        rt = self.rt

        def enter(f):
            th = f.thread
            # An owner blocked in a time-consuming call (busy_frames 0) lets another
            # thread in: UR's external_control enters one in its servo thread while the
            # main loop waits on a socket inside its own.
            owner = rt.critical_owner
            while owner is not None and owner is not th and owner.busy_frames:
                yield None
                owner = rt.critical_owner
            rt.critical_owner = th
            th.critical_depth += 1

        return True, enter

    def _stmt_ExitCritical(self, node, scope):
        rt = self.rt
        error = self._error

        def leave(f):
            th = f.thread
            if th.critical_depth == 0:
                raise error(node, "`exit_critical` without `enter_critical`")
            th.critical_depth -= 1
            if th.critical_depth == 0 and rt.critical_owner is th:
                # Back to an owner blocked inside its own section, if any (a plain loop:
                # this runs at every exit, in the servo loops that the frame budget is for).
                rt.critical_owner = None
                for other in rt.threads:
                    if other.critical_depth and not other.finished:
                        rt.critical_owner = other
                        break

        return False, leave
