"""An explicitly vectorised dot product for the supernodal solves (private numba intrinsic).

The backward substitutions of :func:`~tongue_fem.cholesky._kernels._solve` and ``_solve_many``
spend most of their time in dot products of a factor column with a contiguous buffer. Their sum
order is fixed (so that a matrix gives the same bits on any machine): eight partial sums s_l over
the residues i = l mod 8 of the first 8 floor(n / 8) terms, then

    dot(a, b) = (((s0 + s4) + (s1 + s5)) + ((s2 + s6) + (s3 + s7))) + r,

r the sequential sum of the remaining n mod 8 terms. Written as eight scalar accumulators, LLVM
keeps them scalar (it may not reorder floating-point sums, and does not pack the eight chains into
vectors by itself): one term per cycle. :func:`dot8` emits the same order with two <4 x double>
accumulators, lanes (s0, s1, s2, s3) and (s4, s5, s6, s7): a lane-wise product and sum per term,
as the scalar code does (no fused multiply-add: LLVM contracts fmul/fadd only when told to), and
the combination above from the lanes of their sum. Every operation is the scalar code's own IEEE
operation on the same operands, so the result is the same to the bit, on any target (a target
without 256-bit vectors splits the lanes, with the same operations). On the ICP tongue's damping
operator (its nested-dissection factor, 428,547 nonzeros) a solve took 252-254 instead of 311-323
us with the factor in cache and 461-466 instead of 591-711 us after 32 MB of other traffic (two
interleaved runs of scripts/bench_speed.py ``--solvers``, one core).

:func:`dot8x4` gives the dots of four columns of one array with the same buffer, each in dot8's
order with its own two accumulators: one load of the buffer serves four columns and the four
chains of additions run side by side (the backward substitution's L21^T products, four columns of a
panel at a time).

Called from Python (or with numba's JIT disabled), :func:`dot8` runs the order as plain Python;
compiled code gets the intrinsic through ``numba.extending.overload``. The tests check both
against their own reference of the order (``tests/test_cholesky_simd.py``).

Note for maintainers: numba's cache of a kernel that calls :func:`dot8` is keyed on the kernel's
own source file, so after a change here clear the numba cache of ``_kernels.py`` (its
``__pycache__/_kernels.*.nbi`` and ``.nbc`` files) and of the tests.
"""
from __future__ import annotations

from llvmlite import ir
from numba import types
from numba.core import errors
from numba.extending import intrinsic, overload

_F64 = ir.DoubleType()
_V4 = ir.VectorType(_F64, 4)
_I64 = ir.IntType(64)
_I32 = ir.IntType(32)


def _contiguous_float64(a) -> bool:
    return isinstance(a, types.Array) and a.ndim == 1 and a.dtype == types.float64 and a.layout == "C"


def _emit_dots(builder, cols, pb, n, name: str) -> list:
    """LLVM IR of len(cols) dots in :func:`dot8`'s order, the columns (double*) against one buffer pb
    (double*), n (i64) terms each: per column two <4 x double> accumulators, the buffer's two vectors
    loaded once per eight terms for all columns, each column's n mod 8 remaining terms summed in order,
    then its combination (((s0 + s4) + (s1 + s5)) + ((s2 + s6) + (s3 + s7))) + r. Returns the doubles."""
    fn = builder.function
    entry = builder.block
    head = fn.append_basic_block(f"{name}.head")
    body = fn.append_basic_block(f"{name}.body")
    tail_head = fn.append_basic_block(f"{name}.tail_head")
    tail_body = fn.append_basic_block(f"{name}.tail_body")
    done = fn.append_basic_block(f"{name}.done")
    zero4 = ir.Constant(_V4, [0.0] * 4)
    eight = ir.Constant(_I64, 8)

    def load4(p, offset):
        v = builder.load(builder.bitcast(builder.gep(p, [offset]), _V4.as_pointer()))
        v.align = 8  # float64 alignment, not the vector's
        return v

    # while i + 8 <= n: for each column c: acc0_c += c[i:i+4] * b[i:i+4]; acc1_c += c[i+4:i+8] * b[i+4:i+8]
    builder.branch(head)
    builder.position_at_end(head)
    i = builder.phi(_I64, "i")
    i.add_incoming(ir.Constant(_I64, 0), entry)
    acc = []
    for _ in cols:
        a0, a1 = builder.phi(_V4), builder.phi(_V4)
        a0.add_incoming(zero4, entry)
        a1.add_incoming(zero4, entry)
        acc.append((a0, a1))
    builder.cbranch(builder.icmp_signed("<=", builder.add(i, eight), n), body, tail_head)

    builder.position_at_end(body)
    i4 = builder.add(i, ir.Constant(_I64, 4))
    b0, b1 = load4(pb, i), load4(pb, i4)
    new = [(builder.fadd(a0, builder.fmul(load4(p, i), b0)), builder.fadd(a1, builder.fmul(load4(p, i4), b1)))
           for p, (a0, a1) in zip(cols, acc)]
    i.add_incoming(builder.add(i, eight), body)
    for (a0, a1), (n0, n1) in zip(acc, new):
        a0.add_incoming(n0, body)
        a1.add_incoming(n1, body)
    builder.branch(head)

    # each column's n mod 8 terms left, in order
    builder.position_at_end(tail_head)
    j = builder.phi(_I64, "j")
    j.add_incoming(i, head)
    rs = []
    for _ in cols:
        r = builder.phi(_F64)
        r.add_incoming(ir.Constant(_F64, 0.0), head)
        rs.append(r)
    builder.cbranch(builder.icmp_signed("<", j, n), tail_body, done)

    builder.position_at_end(tail_body)
    bj = builder.load(builder.gep(pb, [j]))
    j.add_incoming(builder.add(j, ir.Constant(_I64, 1)), tail_body)
    for p, r in zip(cols, rs):
        r.add_incoming(builder.fadd(r, builder.fmul(builder.load(builder.gep(p, [j])), bj)), tail_body)
    builder.branch(tail_head)

    builder.position_at_end(done)
    out = []
    for (a0, a1), r in zip(acc, rs):
        w = builder.fadd(a0, a1)
        w0, w1, w2, w3 = (builder.extract_element(w, ir.Constant(_I32, k)) for k in range(4))
        out.append(builder.fadd(builder.fadd(builder.fadd(w0, w1), builder.fadd(w2, w3)), r))
    return out


def dot8(a, b) -> float:
    """sum_i a[i] b[i] over i < len(a) in the fixed order of the module docstring.

    a, b : (n,) float64, len(b) >= len(a) (the callers pass equal lengths); in compiled code both
    1-D C-contiguous (the vector loads need it; anything else is a typing error).
    """
    n = len(a)
    s = [0.0] * 8
    i = 0
    while i + 8 <= n:
        for lane in range(8):
            s[lane] += float(a[i + lane]) * float(b[i + lane])
        i += 8
    r = 0.0
    while i < n:
        r += float(a[i]) * float(b[i])
        i += 1
    return (((s[0] + s[4]) + (s[1] + s[5])) + ((s[2] + s[6]) + (s[3] + s[7]))) + r


@overload(dot8, jit_options={"cache": True})
def _dot8_overload(a, b):
    return lambda a, b: _dot8_vectors(a, b)


@intrinsic
def _dot8_vectors(typingctx, a, b):
    """:func:`dot8` with two <4 x double> accumulators (module docstring)."""
    if not (_contiguous_float64(a) and _contiguous_float64(b)):
        raise errors.TypingError(f"dot8 needs two 1-D C-contiguous float64 arrays, got {a} and {b}")

    def codegen(context, builder, signature, args):
        A = context.make_array(signature.args[0])(context, builder, args[0])
        B = context.make_array(signature.args[1])(context, builder, args[1])
        return _emit_dots(builder, [A.data], B.data, builder.extract_value(A.shape, 0), "dot8")[0]

    return types.float64(a, b), codegen


def dot8x4(L, o0, o1, o2, o3, n, b) -> tuple:
    """(dot8(L[o0:o0 + n], b), ..., dot8(L[o3:o3 + n], b)): four dots in :func:`dot8`'s order.

    L : (N,) float64, the columns at offsets o0..o3 (int) of length n (int, n <= len(b)); b : (n',)
    float64. In compiled code L and b 1-D C-contiguous. Returns four floats.
    """
    return tuple(dot8(L[o:o + n], b[:n]) for o in (o0, o1, o2, o3))


@overload(dot8x4, jit_options={"cache": True})
def _dot8x4_overload(L, o0, o1, o2, o3, n, b):
    return lambda L, o0, o1, o2, o3, n, b: _dot8x4_vectors(L, o0, o1, o2, o3, n, b)


@intrinsic
def _dot8x4_vectors(typingctx, L, o0, o1, o2, o3, n, b):
    """:func:`dot8x4`: per column two <4 x double> accumulators, the buffer's two vectors loaded once
    per eight terms for the four columns; then each column's combination as in :func:`dot8`."""
    if not (_contiguous_float64(L) and _contiguous_float64(b)):
        raise errors.TypingError(f"dot8x4 needs two 1-D C-contiguous float64 arrays, got {L} and {b}")
    ints = (o0, o1, o2, o3, n)
    if not all(isinstance(t, types.Integer) for t in ints):
        raise errors.TypingError(f"dot8x4 needs integer offsets and length, got {ints}")

    def codegen(context, builder, signature, args):
        A = context.make_array(signature.args[0])(context, builder, args[0])
        B = context.make_array(signature.args[6])(context, builder, args[6])
        offs = [context.cast(builder, a, t, types.int64) for a, t in zip(args[1:5], signature.args[1:5])]
        n = context.cast(builder, args[5], signature.args[5], types.int64)
        cols = [builder.gep(A.data, [o]) for o in offs]  # double* of each column
        return context.make_tuple(builder, signature.return_type, _emit_dots(builder, cols, B.data, n, "dot8x4"))

    return types.UniTuple(types.float64, 4)(L, o0, o1, o2, o3, n, b), codegen
