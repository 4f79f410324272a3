"""Explicit 8-lane float32 vector code for the recipe's kernels (:mod:`sb3_tocla.common.fast_recipe`), as numba intrinsics.

Without fast-math the compiler may not reorder a float sum, so it would leave dot products and L1
sums scalar. These intrinsics write them as vector code in one fixed order, the same on any CPU:
:func:`vdot` and :func:`vabs_sum` keep eight partial sums, and :func:`vtrace` updates an
eligibility trace and sums its absolute values in one pass; :func:`fma32` is one fused
multiply-add, as torch's ``add_(t, alpha=...)``.

numba's cache does not see a change of this file in the kernels that use it: clear the cache
(``__pycache__/*.nb*``) after changing it.
"""

from __future__ import annotations

from llvmlite import ir
from numba.core import cgutils, types
from numba.extending import intrinsic

__all__ = ["fma32", "vabs_sum", "vdot", "vtrace"]


@intrinsic
def fma32(typingctx, a, b, c):  # pragma: no cover - compiled
    """a * b + c rounded once (as torch's ``add_(t, alpha=...)``, which is a fused multiply-add)."""
    if not all(isinstance(t, types.Float) and t.bitwidth == 32 for t in (a, b, c)):
        return None

    def codegen(context, builder, signature, args):
        return builder.fma(*args)

    return types.float32(types.float32, types.float32, types.float32), codegen


# The dot products and L1 sums are written as explicit vector code: without fast-math the compiler
# may not reorder a float sum, so it would leave them scalar. Each keeps _LANES partial sums (lane k
# sums the elements k, k + _LANES, ... in order), adds them pairwise, then the remaining elements in
# order: one fixed order, on any CPU.
_LANES = 8
_F32 = ir.FloatType()
_VECTOR = ir.VectorType(_F32, _LANES)


def _is_row(t: types.Type) -> bool:
    return isinstance(t, types.Array) and t.dtype == types.float32 and t.ndim == 1 and t.layout == "C"


def _vector_op(builder: ir.IRBuilder, name: str, n_args: int) -> ir.Function:
    function_type = ir.FunctionType(_VECTOR, [_VECTOR] * n_args)
    return cgutils.get_or_insert_function(builder.module, function_type, f"llvm.{name}.v{_LANES}f32")


def _splat(builder: ir.IRBuilder, value: ir.Value) -> ir.Value:
    vector = ir.Constant(_VECTOR, ir.Undefined)
    for k in range(_LANES):
        vector = builder.insert_element(vector, value, ir.Constant(ir.IntType(32), k))
    return vector


def _lane_sum(builder: ir.IRBuilder, vector: ir.Value) -> ir.Value:
    lanes = [builder.extract_element(vector, ir.Constant(ir.IntType(32), k)) for k in range(_LANES)]
    while len(lanes) > 1:
        lanes = [builder.fadd(lanes[k], lanes[k + 1]) for k in range(0, len(lanes), 2)]
    return lanes[0]


def _lane_loops(builder: ir.IRBuilder, n: ir.Value, block, between, element) -> None:
    """``block(j)`` for j = 0, _LANES, ... while j + _LANES <= n, then ``between()``, then ``element(j)`` for the rest."""
    step = ir.Constant(n.type, _LANES)
    blocks = builder.sdiv(n, step)
    with cgutils.for_range(builder, blocks) as loop:
        block(builder.mul(loop.index, step))
    between()
    with cgutils.for_range_slice(builder, builder.mul(blocks, step), n, ir.Constant(n.type, 1), inc=True) as (j, _):
        element(j)


def _vector_pointer(builder: ir.IRBuilder, pointer: ir.Value, j: ir.Value) -> ir.Value:
    return builder.bitcast(builder.gep(pointer, [j]), _VECTOR.as_pointer())


def _data(context, builder, array_type: types.Array, array: ir.Value) -> ir.Value:
    return context.make_array(array_type)(context, builder, array).data


@intrinsic
def vdot(typingctx, a, b, n):  # pragma: no cover - compiled
    """sum_j a[j] b[j] over the first n elements, in float32 with fused multiply-adds (see _LANES)."""
    if not (_is_row(a) and _is_row(b) and isinstance(n, types.Integer)):
        return None

    def codegen(context, builder, signature, args):
        x, y = (_data(context, builder, t, v) for t, v in zip(signature.args[:2], args[:2], strict=True))
        fma = _vector_op(builder, "fma", 3)
        lanes = cgutils.alloca_once_value(builder, ir.Constant(_VECTOR, None))
        total = cgutils.alloca_once_value(builder, ir.Constant(_F32, 0.0))

        def block(j):
            vx = builder.load(_vector_pointer(builder, x, j), align=4)
            vy = builder.load(_vector_pointer(builder, y, j), align=4)
            builder.store(builder.call(fma, [vx, vy, builder.load(lanes)]), lanes)

        def element(j):
            xj, yj = builder.load(builder.gep(x, [j])), builder.load(builder.gep(y, [j]))
            builder.store(builder.fma(xj, yj, builder.load(total)), total)

        _lane_loops(builder, args[2], block, lambda: builder.store(_lane_sum(builder, builder.load(lanes)), total), element)
        return builder.load(total)

    return types.float32(a, b, n), codegen


def _abs_sum_codegen(builder: ir.IRBuilder, n: ir.Value, vector_at, value_at) -> ir.Value:
    """sum |v| in float64 from float32 lanes, v the vectors ``vector_at(j)`` and then the values ``value_at(j)``."""
    fabs = _vector_op(builder, "fabs", 1)
    lanes = cgutils.alloca_once_value(builder, ir.Constant(_VECTOR, None))
    total = cgutils.alloca_once_value(builder, ir.Constant(ir.DoubleType(), 0.0))

    def block(j):
        builder.store(builder.fadd(builder.load(lanes), builder.call(fabs, [vector_at(j)])), lanes)

    def element(j):
        magnitude = builder.fpext(
            builder.call(builder.module.declare_intrinsic("llvm.fabs", [_F32]), [value_at(j)]), ir.DoubleType()
        )
        builder.store(builder.fadd(builder.load(total), magnitude), total)

    def between():
        builder.store(builder.fpext(_lane_sum(builder, builder.load(lanes)), ir.DoubleType()), total)

    _lane_loops(builder, n, block, between, element)
    return builder.load(total)


@intrinsic
def vabs_sum(typingctx, a, n):  # pragma: no cover - compiled
    """sum_j |a[j]| over the first n elements, in float64 from float32 lanes (see _LANES)."""
    if not (_is_row(a) and isinstance(n, types.Integer)):
        return None

    def codegen(context, builder, signature, args):
        x = _data(context, builder, signature.args[0], args[0])
        return _abs_sum_codegen(
            builder,
            args[1],
            lambda j: builder.load(_vector_pointer(builder, x, j), align=4),
            lambda j: builder.load(builder.gep(x, [j])),
        )

    return types.float64(a, n), codegen


@intrinsic
def vtrace(typingctx, e, h, g, decay, n):  # pragma: no cover - compiled
    """
    e[j] <- e[j] * decay + g * h[j] (ObGD's ``trace.mul_(decay).add_(grad)``, grad = g h) for the first
    n elements, and sum_j |e[j]| afterwards, as :func:`vabs_sum`.
    """
    if not (_is_row(e) and _is_row(h) and g == types.float32 and decay == types.float32 and isinstance(n, types.Integer)):
        return None

    def codegen(context, builder, signature, args):
        x = _data(context, builder, signature.args[0], args[0])
        y = _data(context, builder, signature.args[1], args[1])
        g_value, decay_value = args[2], args[3]
        g_vector, decay_vector = _splat(builder, g_value), _splat(builder, decay_value)

        def vector_at(j):
            pointer = _vector_pointer(builder, x, j)
            old = builder.load(pointer, align=4)
            gradient = builder.fmul(g_vector, builder.load(_vector_pointer(builder, y, j), align=4))
            new = builder.fadd(builder.fmul(old, decay_vector), gradient)
            builder.store(new, pointer, align=4)
            return new

        def value_at(j):
            pointer = builder.gep(x, [j])
            gradient = builder.fmul(g_value, builder.load(builder.gep(y, [j])))
            new = builder.fadd(builder.fmul(builder.load(pointer), decay_value), gradient)
            builder.store(new, pointer)
            return new

        return _abs_sum_codegen(builder, args[4], vector_at, value_at)

    return types.float64(e, h, g, decay, n), codegen
