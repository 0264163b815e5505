"""An MPC as a discrete python-control block (Figure 10 in a block diagram).

No paper equations here: the block wraps any controller of :mod:`.controllers` or
:mod:`.embedding` so that ``control.interconnect`` and ``input_output_response`` can
close the loop of Figure 1, and the same simulation run twice gives the same response.
"""
import control
import numpy as np

__all__ = ["mpc_block"]

#: the signals a block can put out, and their sizes from a controller
_SIGNALS = {"u": lambda c: c.model.m, "x_hat": lambda c: c.model.n,
            "d_hat": lambda c: c.model.nd, "status": lambda c: 1}


def mpc_block(controller, name="mpc", outputs=("u",)):
    """A controller as a discrete ``control.NonlinearIOSystem`` with inputs y, y_sp.

    The block has one state, the sample counter k (initial value 0). Its memory is
    the controller's whole state (:meth:`~.controllers.OffsetFreeMPC.snapshot`) at
    each k: at k = 0 it starts from the state the controller had when the block was
    made, so running ``input_output_response`` twice gives the same response.
    python-control evaluates output functions several times per step while it
    resolves an interconnection, with provisional inputs at first: the block solves
    once per distinct (k, inputs), and a repeated call returns the memoised answer
    and the controller state that went with it.

    Parameters
    ----------
    controller : OffsetFreeMPC
        Any of the MPCs (reset it first for a fresh start).
    name : str, default "mpc"
    outputs : sequence of {"u", "x_hat", "d_hat", "status"}, default ("u",)
        Signals of the block: the valve inputs u[i], the estimates x_hat[i] and
        d_hat[i], and the sample's :class:`~.status.Status` code (``status``).

    Returns
    -------
    control.NonlinearIOSystem
        Inputs ``y[i]``, ``y_sp[i]``; state ``k``; the chosen outputs.

    Examples
    --------
    >>> import numpy as np, control
    >>> from stictiontools import QuadrupleTank
    >>> from stictiontools.mpc import StictionUnawareMPC
    >>> tank = QuadrupleTank(); xi0 = tank.steady_state([39.58, 38.15])
    >>> mpc = StictionUnawareMPC(tank.discretize(5.0), N=5, Q=np.eye(4), x0=xi0,
    ...                          u0=[39.58, 38.15])
    >>> block = mpc_block(mpc, outputs=("u", "status"))
    >>> block.output_labels
    ['u[0]', 'u[1]', 'status']
    """
    unknown = [s for s in outputs if s not in _SIGNALS]
    if unknown or not outputs:
        raise ValueError(f"outputs must be a non-empty selection of {list(_SIGNALS)} "
                         f"(got {list(outputs)})")
    p = controller.model.p
    initial = controller.snapshot()
    memo = {"k": None, "before": None, "seen": {}}

    def signals():
        info = controller.last
        parts = {"u": info.u, "x_hat": info.x_hat, "d_hat": info.d_hat,
                 "status": [float(info.status.code)]}
        return np.concatenate([np.asarray(parts[s], float).ravel() for s in outputs])

    def output(t, x, inputs, params):
        k = int(round(float(x[0])))
        if memo["k"] is None or k < memo["k"] or (k == 0 and memo["k"] != 0):
            controller.restore(initial)          # a new simulation
            memo.update(k=None)
        if memo["k"] != k:                       # a new sample: from the current state
            memo.update(k=k, before=controller.snapshot(), seen={})
        key = inputs.tobytes()
        if key in memo["seen"]:                  # same inputs again: the same answer
            out, after = memo["seen"][key]
            controller.restore(after)
            return out
        controller.restore(memo["before"])
        controller.step(inputs[:p], inputs[p:])
        out = signals()
        memo["seen"][key] = (out, controller.snapshot())
        return out

    labels = []
    for s in outputs:
        labels += ["status"] if s == "status" else [f"{s}[{i}]" for i in
                                                    range(_SIGNALS[s](controller))]
    return control.nlsys(lambda t, x, u, params: x + 1.0, output, name=name,
                         dt=controller.model.dt, states=["k"],
                         inputs=[f"y[{i}]" for i in range(p)]
                         + [f"y_sp[{i}]" for i in range(p)], outputs=labels)
