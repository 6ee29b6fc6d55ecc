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
        n = builder.extract_value(A.shape, 0)
        pa, pb = A.data, B.data  # double*
        fn = builder.function
        entry = builder.block
        head = fn.append_basic_block("dot8.head")
        body = fn.append_basic_block("dot8.body")
        tail_head = fn.append_basic_block("dot8.tail_head")
        tail_body = fn.append_basic_block("dot8.tail_body")
        done = fn.append_basic_block("dot8.done")
        zero4 = ir.Constant(_V4, [0.0] * 4)
        eight = ir.Constant(_I64, 8)

        # while i + 8 <= n: acc0 += a[i:i+4] * b[i:i+4]; acc1 += a[i+4:i+8] * b[i+4:i+8]
        builder.branch(head)
        builder.position_at_end(head)
        i = builder.phi(_I64, "i")
        acc0 = builder.phi(_V4, "acc0")
        acc1 = builder.phi(_V4, "acc1")
        i.add_incoming(ir.Constant(_I64, 0), entry)
        acc0.add_incoming(zero4, entry)
        acc1.add_incoming(zero4, entry)
        builder.cbranch(builder.icmp_signed("<=", builder.add(i, eight), n), body, tail_head)

        builder.position_at_end(body)

        def load4(p, offset):
            v = builder.load(builder.bitcast(builder.gep(p, [offset]), _V4.as_pointer()))
            v.align = 8  # float64 alignment, not the vector's
            return v

        i4 = builder.add(i, ir.Constant(_I64, 4))
        new0 = builder.fadd(acc0, builder.fmul(load4(pa, i), load4(pb, i)))
        new1 = builder.fadd(acc1, builder.fmul(load4(pa, i4), load4(pb, i4)))
        i.add_incoming(builder.add(i, eight), body)
        acc0.add_incoming(new0, body)
        acc1.add_incoming(new1, body)
        builder.branch(head)

        # r = sum of the n mod 8 terms left, in order
        builder.position_at_end(tail_head)
        j = builder.phi(_I64, "j")
        r = builder.phi(_F64, "r")
        j.add_incoming(i, head)
        r.add_incoming(ir.Constant(_F64, 0.0), head)
        builder.cbranch(builder.icmp_signed("<", j, n), tail_body, done)

        builder.position_at_end(tail_body)
        term = builder.fmul(builder.load(builder.gep(pa, [j])), builder.load(builder.gep(pb, [j])))
        j.add_incoming(builder.add(j, ir.Constant(_I64, 1)), tail_body)
        r.add_incoming(builder.fadd(r, term), tail_body)
        builder.branch(tail_head)

        # (((s0 + s4) + (s1 + s5)) + ((s2 + s6) + (s3 + s7))) + r
        builder.position_at_end(done)
        w = builder.fadd(acc0, acc1)
        w0, w1, w2, w3 = (builder.extract_element(w, ir.Constant(_I32, k)) for k in range(4))
        return builder.fadd(builder.fadd(builder.fadd(w0, w1), builder.fadd(w2, w3)), r)

    return types.float64(a, b), codegen
