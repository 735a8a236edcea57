"""Form compilation: every form in liverfx goes through :func:`compile_form`.

Two reasons for one helper. First, UFL's estimated quadrature degree for hyperelastic forms with J^(-2/3) is
huge (one Newton iteration was measured 100x slower), so every integral must carry a degree chosen on purpose:
the helper sets it where the integral has none and refuses a form that ends up without one. Second, the JIT
options (optimisation flags, cache folder) are set once here, and the time spent compiling is recorded so that
benchmarks can report it apart from the solve.
"""

from __future__ import annotations

import logging
import os
import shlex
import time
from pathlib import Path

import ufl

from liverfx import _compat

#: Seconds spent in dolfinx.fem.form (JIT compilation or a cache hit), summed over the process.
compile_seconds: dict[str, float] = {"total": 0.0}
#: How many forms and expressions were compiled (JIT or cache hit) in this process: a model evaluated again with
#: new parameter values must not add to them (tests/test_model.py counts).
compile_counts: dict[str, int] = {"forms": 0, "expressions": 0}


#: Seconds a process waits for another process compiling the same form into the shared cache (pytest workers,
#: independent jobs on one node) before dolfinx gives up. dolfinx's default, 10 s, is shorter than the compilation
#: of a Mooney-Rivlin + Prony Jacobian; a compilation killed half-way leaves its .c file behind, and every later
#: run waits this long before the TimeoutError that names the file to remove, so the wait is not longer than it
#: needs to be.
JIT_WAIT_S = 120


#: The C compiler's flags for the generated kernels (``LIVERFX_JIT_CFLAGS`` overrides them). ``-fno-math-errno``
#: lets the compiler treat pow, sqrt and log as pure functions: a hyperelastic kernel calls pow(J, -2/3) and the
#: like again and again with the same argument, and only without errno can those calls be merged. Measured
#: (axisymmetric P2, 3,906 and 15,194 dofs, benchmarks/kernels.py): the Mooney-Rivlin 5 Jacobian assembles 2.6 to
#: 3.0 times faster, with the same matrix norm to the last bit (and a needle run's forces bit for bit); liverfx
#: never reads errno. dolfinx's own default is ``-O2 -g0``.
#: ``-march=native`` is left out on purpose: a cache shared by cluster nodes of different CPUs would hand one
#: node another's instructions; ``-ffast-math`` changes results and sets flush-to-zero for the whole process.
JIT_CFLAGS = "-O2 -g0 -fno-math-errno"


def jit_options() -> dict:
    """JIT options for every form: ``LIVERFX_JIT_CFLAGS`` and ``LIVERFX_JIT_CACHE`` override the defaults."""
    flags = shlex.split(os.environ.get("LIVERFX_JIT_CFLAGS", JIT_CFLAGS))
    options = {"cffi_extra_compile_args": flags, "timeout": JIT_WAIT_S}
    cache = os.environ.get("LIVERFX_JIT_CACHE")
    if cache:
        options["cache_dir"] = str(Path(cache).expanduser())
    return options


def _not_a_compiler_command(record: logging.LogRecord) -> bool:
    """cffi builds every JIT module through distutils, which logs each compiler command at INFO on the root logger
    (and some setuptools releases leave the root level at INFO); a cold form cache (forms, expressions, and the elements dolfinx compiles
    when a function space is made) would print about a hundred such lines into a demo's output. Warnings and
    errors, and every other INFO record, pass."""
    if record.levelno >= logging.WARNING:
        return True
    path = record.pathname.replace("\\", "/")
    return not any(part in path for part in ("/distutils/", "/_distutils/", "/cffi/"))


if _not_a_compiler_command not in logging.getLogger().filters:
    logging.getLogger().addFilter(_not_a_compiler_command)


def with_quadrature_degree(ufl_form: ufl.Form, quadrature_degree: int | None) -> ufl.Form:
    """``ufl_form`` with ``quadrature_degree`` on every integral that does not set its own."""
    integrals = []
    for integral in ufl_form.integrals():
        metadata = dict(integral.metadata())
        if "quadrature_degree" not in metadata:
            if quadrature_degree is None:
                raise ValueError(
                    f"an integral over {integral.integral_type()} (subdomain {integral.subdomain_id()}) has no "
                    "quadrature degree: pass quadrature_degree= or build the measure with "
                    "metadata={'quadrature_degree': q}")
            metadata["quadrature_degree"] = int(quadrature_degree)
        integrals.append(integral.reconstruct(metadata=metadata))
    return ufl.Form(integrals)


def with_integrals_merged(ufl_form: ufl.Form) -> ufl.Form:
    """``ufl_form`` with the integrals that share a domain, a subdomain and metadata summed into one. The same
    form, but faster to assemble: with two separate contact integrals on one facet group beside the cell integral,
    dolfinx 0.5's Jacobian of the node-release demo assembled in 7.6 ms, merged in 4.4 ms, as fast as its cell integral
    alone (the same matrix to the last bit)."""
    groups: dict[tuple, list] = {}
    for integral in ufl_form.integrals():
        key = (integral.integral_type(), integral.ufl_domain(), integral.subdomain_id(),
               id(integral.subdomain_data()), repr(sorted(integral.metadata().items())))
        groups.setdefault(key, []).append(integral)
    if all(len(group) == 1 for group in groups.values()):
        return ufl_form
    return ufl.Form([group[0] if len(group) == 1 else
                     group[0].reconstruct(integrand=sum((i.integrand() for i in group[1:]), group[0].integrand()))
                     for group in groups.values()])


def compile_form(ufl_form: ufl.Form, *, quadrature_degree: int | None = None, label: str = "form"):
    """Compile ``ufl_form`` with an explicit quadrature degree and liverfx's JIT options, its integrals over
    the same subdomain with the same metadata merged (:func:`with_integrals_merged`)."""
    if ufl_form is None or ufl_form.empty():
        raise ValueError(f"{label}: the form is empty")
    prepared = with_integrals_merged(with_quadrature_degree(ufl_form, quadrature_degree))
    start = time.perf_counter()
    compiled = _compat.form(prepared, jit_options=jit_options())
    elapsed = time.perf_counter() - start
    compile_seconds["total"] += elapsed
    compile_seconds[label] = compile_seconds.get(label, 0.0) + elapsed
    compile_counts["forms"] += 1
    return compiled


def compile_expression(ufl_expression, points):
    """Compile an expression to evaluate at reference ``points`` with liverfx's JIT options."""
    start = time.perf_counter()
    compiled = _compat.expression(ufl_expression, points, jit_options=jit_options())
    compile_seconds["total"] += time.perf_counter() - start
    compile_counts["expressions"] += 1
    return compiled
