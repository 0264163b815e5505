"""python-control blocks: valves as nonlinear-with-memory systems and plant (3).

A :class:`ValveBlock` is a discrete ``control.NonlinearIOSystem`` with state chi_{k-1}
and output chi_k = phi(chi_{k-1}, u_k) (feedthrough), its law bound to the instance;
:func:`hammerstein` interconnects valves and process into the extended Hammerstein
plant (3) with named signals u -> chi -> y.
"""
import control
import numpy as np

from ._checks import as_finite
from .processes import DiscreteProcess
from .valves import HeStiction

__all__ = ["ValveBlock", "valve", "hammerstein", "HammersteinPlant", "HammersteinSystem"]


class ValveBlock(control.NonlinearIOSystem):
    """A bank of valves as a discrete python-control block.

    The law (e.g. :class:`~stictiontools.valves.HeStiction`) is bound to the block,
    not to python-control's ``params`` dict: ``interconnect`` merges the ``params`` of
    all blocks into one dict, so two valves that both used keys ``fs``/``fd`` there
    would silently share the last one's values (docs/facts.md).

    Parameters
    ----------
    law : HeStiction or StenmanStiction
        A law with ``step(x_prev, u)``; its ``m`` valves are this block's signals.
    dt : float
        Sample time (must equal the process's).
    name : str, optional
    inputs, outputs, states : list of str, optional
        Signal names; default ``u[i]``, ``chi[i]``, ``chi_prev[i]``.
    offset : int, default 0
        Index of this block's first valve in the plant (for default names).

    Examples
    --------
    >>> v = valve(fs=5.0, fd=2.0, dt=1.0)
    >>> v.output(0, [0.0], [6.0]).round(2).tolist()
    [7.96]
    """

    def __init__(self, law, dt, *, name=None, inputs=None, outputs=None,
                 states=None, offset=0):
        self.law = law
        dt = float(as_finite("dt", dt, positive=True))
        m = law.m
        idx = range(offset, offset + m)
        super().__init__(
            self._phi, self._phi, dt=dt, name=name,
            inputs=inputs or [f"u[{i}]" for i in idx],
            outputs=outputs or [f"chi[{i}]" for i in idx],
            states=states or [f"chi_prev[{i}]" for i in idx])

    def _phi(self, t, x, u, params=None):
        return np.asarray(self.law.step(x, u), dtype=float).reshape(-1)

    def linearize(self, x0, u0=None, t=0, params=None, eps=None,
                  copy_names=False, **kwargs):
        """Linearization in the valve mode active at (x0, u0).

        A finite-difference linearization of a stiction law is meaningless (0 while
        stuck, 2e5 at the band edge); this one is the Jacobian of the active branch
        of (5): stick gives A = 1, B = 0; slip A = 1 - M, B = M; healthy A = 0, B = 1.
        """
        x0 = np.broadcast_to(np.asarray(x0, float), (self.nstates,))
        u0 = np.broadcast_to(np.asarray(0.0 if u0 is None else u0, float),
                             (self.ninputs,))
        dx, du = (np.broadcast_to(d, (self.nstates,)) for d in self.law.partials(x0, u0))
        A, B = np.diag(dx), np.diag(du)
        names = {}
        if copy_names:
            names = dict(inputs=self.input_labels, outputs=self.output_labels,
                         states=self.state_labels,
                         name=self.name + "$linearized" if kwargs.get("name") is None
                         else kwargs["name"])
        return control.ss(A, B, A, B, dt=self.dt, **names)


def valve(fs, fd, M=1.99, dt=1.0, limits=(0.0, 100.0), **kwargs):
    """A :class:`ValveBlock` with He's semiphysical law (4)/(5); see :class:`HeStiction`.

    Parameters
    ----------
    fs, fd : float or array_like, shape (m,)
        Static and dynamic friction of each valve (% of travel), 0 <= fd <= fs.
    M : float or array_like, default 1.99
        Slip overshoot factor, 0 < M < 2.
    dt : float, default 1.0
        Sample time of the block (must match the process's).
    limits : (float, float) or None, default (0, 100)
        Travel limits.
    **kwargs
        python-control keywords of the block: ``name``, ``inputs``, ``outputs``.

    Returns
    -------
    ValveBlock

    Examples
    --------
    >>> v = valve(fs=[6.0, 0.0], fd=[2.0, 0.0], dt=5.0, name="valves")
    >>> v.ninputs, v.input_labels
    (2, ['u[0]', 'u[1]'])
    """
    return ValveBlock(HeStiction(fs, fd, M, limits), dt, **kwargs)


class HammersteinPlant:
    """Plant (3) as data: valve blocks followed by a discrete process.

    Evaluates each block once per sample (what :mod:`stictiontools.simulate` uses);
    ``plant.iosys`` is the same plant as a python-control interconnection.

    Parameters
    ----------
    valves : list of ValveBlock
        The valve blocks, wired to the process inputs by position.
    process : DiscreteProcess
        The process (3) behind the valves.
    iosys : HammersteinSystem, optional
        The same plant as a python-control interconnection.
    """

    def __init__(self, valves, process, iosys=None):
        self.valves, self.process, self.iosys = list(valves), process, iosys
        self.m = process.m
        self.nz = self.m + process.n
        self._slices, start = [], 0
        for v in self.valves:
            self._slices.append(slice(start, start + v.ninputs))
            start += v.ninputs
        self.law = _merged_law([v.law for v in self.valves])

    def valve_step(self, chi_prev, u):
        """chi_k = phi(chi_{k-1}, u_k) for all valves."""
        if self.law is not None:
            return self.law.step(chi_prev, u)
        out = np.empty(self.m)
        for v, s in zip(self.valves, self._slices):
            out[s] = v.law.step(chi_prev[s], u[s])
        return out

    def valve_step_list(self, chi_prev, u):
        """:meth:`valve_step` on lists of floats (the simulator's fast path)."""
        if self.law is not None:
            return self.law.step_list(chi_prev, u)
        return self.valve_step(np.array(chi_prev), np.array(u)).tolist()

    def valve_partials(self, chi_prev, u):
        """Diagonals of dchi/dchi_prev and dchi/du in the active modes."""
        dx, du = np.empty(self.m), np.empty(self.m)
        for v, s in zip(self.valves, self._slices):
            dx[s], du[s] = v.law.partials(chi_prev[s], u[s])
        return dx, du


def _merged_law(laws):
    """One HeStiction for all the valves when every bank is He's law with the same
    travel limits (one call per sample instead of one per bank), else None."""
    if not all(type(law) is HeStiction and law.limits == laws[0].limits for law in laws):
        return None
    cat = [np.concatenate([np.atleast_1d(getattr(law, k)) for law in laws])
           for k in ("fs", "fd", "M")]
    return HeStiction(*cat, limits=laws[0].limits)


class HammersteinSystem(control.InterconnectedSystem):
    """The python-control interconnection that :func:`hammerstein` returns.

    An ``InterconnectedSystem`` in every respect, with two additions: ``hammerstein``,
    the plant as data for the fast simulators, and a mode-aware :meth:`linearize`
    (``control.linearize(plant, ...)`` calls it): the valves' Jacobians in their
    active modes, never finite differences across a stick-band edge.

    Parameters
    ----------
    syslist, connections, inplist, outlist, params, warn_duplicate, connection_type
        As ``control.InterconnectedSystem``; built by :func:`hammerstein`.
    **kwargs
        ``name``, ``inputs``, ``outputs``, ``states``, ``dt``.
    """

    def linearize(self, x0, u0=None, t=0, params=None, eps=None, copy_names=False,
                  **kwargs):
        """Plant (3) linearized at z = `x0`, u = `u0` in the active valve modes.

        Returns
        -------
        control.StateSpace
            dz+/dz, dz+/du, and the outputs [y; chi] with chi's feedthrough from u.
        """
        from .linearize import linearize_plant
        sys = linearize_plant(self, x0, 0.0 if u0 is None else u0)
        if copy_names:
            sys = control.ss(sys, inputs=self.input_labels, outputs=self.output_labels,
                             states=self.state_labels,
                             name=kwargs.get("name") or self.name + "$linearized")
        return sys


def hammerstein(valves, process, *, name="plant"):
    """Interconnect valve blocks and a process into the extended Hammerstein plant (3).

    The valves drive the process inputs in order, by position: the first block's
    valves are process inputs 0, 1, ..., the next block's follow. The plant's state is
    z = [chi_{k-1}, xi_k] (valves first, as in (3)), its inputs the valve inputs
    ``u[i]`` and its outputs the process outputs followed by the valve positions
    ``chi[i]``, numbered over all valves whatever the blocks call them.

    Parameters
    ----------
    valves : ValveBlock or list of ValveBlock
        Valves in the order of the process inputs; healthy valves are blocks with
        fS = fD = 0. Each block needs a distinct name.
    process : DiscreteProcess or discrete python-control system
    name : str, default "plant"

    Returns
    -------
    HammersteinSystem
        A ``control.InterconnectedSystem`` with attribute ``hammerstein``: a
        :class:`HammersteinPlant` for fast loops.

    Examples
    --------
    >>> from stictiontools.processes import QuadrupleTank
    >>> proc = QuadrupleTank().discretize(dt=5.0)
    >>> plant = hammerstein([valve(6.0, 2.0, dt=5.0, name="V1"),
    ...                      valve(0.0, 0.0, dt=5.0, name="V2")], proc)
    >>> plant.input_labels, plant.output_labels
    (['u[0]', 'u[1]'], ['y[0]', 'y[1]', 'chi[0]', 'chi[1]'])
    """
    from .processes import as_process
    valves = [valves] if isinstance(valves, ValveBlock) else list(valves)
    if not valves or not all(isinstance(v, ValveBlock) for v in valves):
        raise TypeError("valves must be a ValveBlock or a non-empty list of them")
    proc = as_process(process)
    proc_sys = process.to_iosys() if isinstance(process, DiscreteProcess) else process
    for v in valves:
        if not proc_sys.isdtime(strict=True) or v.dt != proc_sys.dt:
            raise ValueError(f"dt of valve block {v.name!r} is {v.dt}, the process's "
                             f"is {proc_sys.dt}: they must be equal")
    m = sum(v.ninputs for v in valves)
    if m != proc_sys.ninputs:
        raise ValueError(f"valves must drive all {proc_sys.ninputs} process inputs "
                         f"(got {m} valves in {len(valves)} blocks)")
    names = [v.name for v in valves] + [proc_sys.name]
    if len(set(names)) != len(names):
        raise ValueError(f"valves and process need distinct names (got {names})")
    connections, inputs, chi_names, start = [], [], [], 0
    for v in valves:
        for j in range(v.ninputs):
            connections.append([f"{proc_sys.name}.{proc_sys.input_labels[start + j]}",
                                f"{v.name}.{v.output_labels[j]}"])
        inputs += [f"{v.name}.{s}" for s in v.input_labels]
        chi_names += [f"{v.name}.{s}" for s in v.output_labels]
        start += v.ninputs
    ys = [f"{proc_sys.name}.{s}" for s in proc_sys.output_labels]
    sys = control.interconnect(
        valves + [proc_sys], connections=connections, inplist=inputs,
        outlist=ys + chi_names, dt=proc_sys.dt, name=name,
        inputs=[f"u[{i}]" for i in range(m)],
        outputs=list(proc_sys.output_labels) + [f"chi[{i}]" for i in range(m)])
    sys.__class__ = HammersteinSystem      # the same object, with a mode-aware linearize
    sys.hammerstein = HammersteinPlant(valves, proc, sys)
    return sys
