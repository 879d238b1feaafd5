"""The garbage collector never destroys PETSc solvers: on 2 ranks it runs at different
moments, and a collective destroy from ``__del__`` deadlocked a two-rank benchmark (rank 0
in ``NewtonSolver.__del__`` destroying a SNES with a live MUMPS factorisation, rank 1 in a
collective JIT broadcast).

The script below reproduces that order deterministically: a tensile test with a factorised
tangent is left in a reference cycle, rank 0 alone runs the cyclic collector, then both
ranks enter a collective. With a destroy in ``__del__`` rank 0 blocks inside MUMPS's
collective termination while rank 1 waits in the allreduce: the run never ends (the
subprocess timeout fails the test; checked: with the old ``__del__`` it hangs in it). Here it must finish, and the dropped objects are freed
by the collective cleanup.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

SCRIPT = textwrap.dedent('''
    import gc, sys
    gc.disable()
    from fenics_fibers._mpi import MPI
    from fenics_fibers.network import LatticeParameters, generate_network
    from fenics_fibers.scenes.probes import ProbeOptions
    from fenics_fibers.scenes.tensile import TensileOptions, TensileTest
    from fenics_fibers.solver.newton import petsc_garbage_cleanup
    comm = MPI.COMM_WORLD
    net = generate_network(LatticeParameters(cells=3, cell_size=5.0, z=3.7, jitter=1.0, seed=2, radius=0.1))
    test = TensileTest(net, TensileOptions(strains=[0.01], fields=False, probes=ProbeOptions(count=2)), comm=comm)
    test.run(sys.argv[1])  # Newton factorised the tangent with MUMPS on both ranks
    test.cycle = test      # only the cyclic collector can free it now
    del test
    if comm.rank == 0:
        gc.collect()       # rank 0 alone: a destroy here would wait for rank 1
    total = comm.allreduce(1)
    petsc_garbage_cleanup(comm)
    gc.collect()
    print("done", total, flush=True)
''')


def test_dropped_solvers_do_not_deadlock_two_ranks(tmp_path):
    mpiexec = Path(sys.executable).parent / "mpiexec"
    if not mpiexec.exists():
        mpiexec = "mpiexec"
    script = tmp_path / "gc_order.py"
    script.write_text(SCRIPT)
    res = subprocess.run([str(mpiexec), "-n", "2", sys.executable, str(script), str(tmp_path / "out")],
                         capture_output=True, text=True, cwd=tmp_path, timeout=120,
                         env={**os.environ, "MPLBACKEND": "Agg"})
    assert res.returncode == 0, res.stderr[-3000:]
    assert res.stdout.count("done 2") == 2, res.stdout
