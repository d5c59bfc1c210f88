"""Calling compiled numba kernels without numba's per-call type dispatch, and borrowing the
arrays of a kernel's bundles without reference counting."""

from __future__ import annotations

from typing import Any

from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

__all__ = ["entry_point", "borrow", "wrapper_address"]


def entry_point(kernel: Any, args: tuple) -> Any:
    """The compiled entry of ``kernel`` for the types of ``args`` (compiled or loaded from the
    cache if needed). Calling it skips numba's per-call type dispatch, which costs ~7 us per step
    for the bundles at B = 1 (typing each array of a namedtuple in Python); it must only get
    arguments of exactly these types (the core passes its own arrays, of fixed dtypes and layouts).
    Under a profiler the core calls the dispatcher instead, so profiles show the kernels' source."""
    if not hasattr(kernel, "overloads"):  # NUMBA_DISABLE_JIT: a plain function
        return kernel
    sig = tuple(kernel.typeof_pyval(a) for a in args)
    kernel.compile(sig)
    return getattr(kernel.overloads.get(sig), "entry_point", None) or kernel


def wrapper_address(kernel: Any, sig: Any) -> int | None:
    """The address of ``kernel``'s C-ABI wrapper compiled for the numba signature ``sig`` (compiled or
    loaded from the cache if needed), for compiled code to call it through a function pointer
    (``trajectories.sample_batch``); None when ``kernel`` is not compiled (``NUMBA_DISABLE_JIT``)."""
    if not hasattr(kernel, "get_compile_result"):
        return None
    kernel.compile(sig.args)
    cres = kernel.get_compile_result(sig)
    return int(cres.library.get_pointer_to_function(cres.fndesc.llvm_cfunc_wrapper_name)) or None


def _borrowed(context, builder, ty, val):
    ary = cgutils.create_struct_proxy(ty)(context, builder, value=val)
    ary.meminfo = cgutils.get_null_value(ary.meminfo.type)
    ary.parent = cgutils.get_null_value(ary.parent.type)
    return ary._getvalue()


@intrinsic
def borrow(typingctx, x):
    """``x`` (an array or a tuple, e.g. a kernel's bundle) with its arrays' reference counts
    detached (null meminfo): numba then skips their atomic reference counting (with the blocks of
    envs, ~1 us per env-step less on the serial kernels, docs/performance.md). Only for
    arrays that outlive the borrowing kernel call (the caller's own), never for one the kernel
    allocates or returns."""
    if isinstance(x, types.Array):
        def codegen(context, builder, sig, args):
            return _borrowed(context, builder, sig.args[0], args[0])
        return x(x), codegen
    if isinstance(x, types.BaseTuple):
        def codegen(context, builder, sig, args):
            out = args[0]
            for i, ty in enumerate(sig.args[0]):
                if isinstance(ty, types.Array):
                    out = builder.insert_value(out, _borrowed(context, builder, ty, builder.extract_value(out, i)), i)
            return out
        return x(x), codegen
    return None
