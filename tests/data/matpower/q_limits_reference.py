"""Independent check of case_ACTIVSg2000's stored solution with reactive limits (numpy +
scipy only; a plain Newton power flow written from MATPOWER's equations, not the project's
code). Run: python3 q_limits_reference.py [matpower|back]

- matpower: MATPOWER's enforce_q_lims = 1 (switch every violating PV bus to PQ at its
  limit, never back). Measured: 296 buses at a limit (counting PV-typed buses without an
  in-service unit, which are PQ at Q = 0 either way), max |dVM| 3.57e-2 pu (bus 8088).
- back (default): also return a switched bus to PV when its |V| ends on the wrong side of
  its set-point (as generator/src/powerflow_limits.rs does, once per bus). Measured: 257
  buses at a limit (counted as above), max |dVM| 6.65e-5 pu
  (bus 1015), max |dVA| 4.62e-2 deg (bus 1031), a common offset: the stored solution's P
  residual is up to 5.7e-4 pu at a PV bus (tests/tests/import_matpower.rs).
"""
import re
import sys

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spl


def read_m(path):
    text = re.sub(r"%[^\n]*", "", open(path).read())
    ppc = {"baseMVA": float(re.search(r"mpc\.baseMVA\s*=\s*([\d.]+)", text).group(1))}
    for key in ["bus", "gen", "branch"]:
        body = re.search(r"mpc\." + key + r"\s*=\s*\[(.*?)\]", text, re.S).group(1)
        ppc[key] = np.array([list(map(float, r.split()))
                             for r in re.split(r"[;\n]", body) if r.strip()])
    return ppc


c = read_m("case_ACTIVSg2000.m")
base, bus, gen, br = c["baseMVA"], c["bus"], c["gen"], c["branch"]
nb = len(bus)
idx = {int(b): i for i, b in enumerate(bus[:, 0])}
br = br[br[:, 10] > 0]
f = np.array([idx[int(x)] for x in br[:, 0]])
t = np.array([idx[int(x)] for x in br[:, 1]])
ys = 1 / (br[:, 2] + 1j * br[:, 3])
tap = np.where(br[:, 8] == 0, 1, br[:, 8]) * np.exp(1j * np.pi / 180 * br[:, 9])
ytt = ys + 1j * br[:, 4] / 2
Y = sp.csr_matrix((np.r_[ytt / (tap * np.conj(tap)), -ys / np.conj(tap), -ys / tap, ytt],
                   (np.r_[f, f, t, t], np.r_[f, t, f, t])), (nb, nb))
Y = Y + sp.diags((bus[:, 4] + 1j * bus[:, 5]) / base)
gen = gen[gen[:, 7] > 0]
gb = np.array([idx[int(x)] for x in gen[:, 0]])
btype = bus[:, 1].astype(int)
sd = (bus[:, 2] + 1j * bus[:, 3]) / base
vm_s, va_s = bus[:, 7], bus[:, 8]
vset = np.ones(nb)
vset[gb] = gen[:, 5]
qmax, qmin = np.zeros(nb), np.zeros(nb)
np.add.at(qmax, gb, gen[:, 3] / base)
np.add.at(qmin, gb, gen[:, 4] / base)


def newton(bt, qfix):
    ref = np.where(bt == 3)[0]
    pv, pq = np.where(bt == 2)[0], np.where(bt == 1)[0]
    pvpq = np.r_[pv, pq]
    sg = np.zeros(nb, complex)
    np.add.at(sg, gb, gen[:, 1] / base)
    sbus = sg.real + 1j * qfix - sd
    v = np.where(bt != 1, vset, 1.0) * np.exp(1j * np.pi / 180 * va_s[ref[0]]) + 0j
    for _ in range(30):
        i = Y @ v
        mis = v * np.conj(i) - sbus
        F = np.r_[mis[pvpq].real, mis[pq].imag]
        if np.max(np.abs(F)) < 1e-10:
            q = (v * np.conj(Y @ v)).imag + sd.imag
            return v, q
        dva = 1j * sp.diags(v) @ np.conj(sp.diags(i) - Y @ sp.diags(v))
        vn = v / np.abs(v)
        dvm = sp.diags(v) @ np.conj(Y @ sp.diags(vn)) + sp.diags(np.conj(i) * vn)
        J = sp.vstack([sp.hstack([dva[pvpq][:, pvpq].real, dvm[pvpq][:, pq].real]),
                       sp.hstack([dva[pq][:, pvpq].imag, dvm[pq][:, pq].imag])]).tocsc()
        dx = spl.spsolve(J, F)
        va, vm = np.angle(v), np.abs(v)
        va[pvpq] -= dx[:len(pvpq)]
        vm[pq] -= dx[len(pvpq):]
        v = vm * np.exp(1j * va)
    raise SystemExit("diverged")


mode = sys.argv[1] if len(sys.argv) > 1 else "back"
bt, qfix = btype.copy(), np.zeros(nb)
at_max = np.zeros(nb, bool)
v, q = newton(bt, qfix)
returned = set()
for _ in range(3 * nb + 1):
    changed = False
    for i in range(nb):
        if bt[i] == 2 and (q[i] > qmax[i] + 1e-6 or q[i] < qmin[i] - 1e-6):
            at_max[i] = q[i] > qmax[i]
            bt[i], qfix[i], changed = 1, (qmax[i] if at_max[i] else qmin[i]), True
        elif mode == "back" and btype[i] == 2 and bt[i] == 1 and i not in returned:
            if (at_max[i] and abs(v[i]) > vset[i] + 1e-8) or (not at_max[i] and abs(v[i]) < vset[i] - 1e-8):
                bt[i], qfix[i], changed = 2, 0.0, True
                returned.add(i)
    if not changed:
        break
    v, q = newton(bt, qfix)
dvm = np.abs(np.abs(v) - vm_s)
dva = np.abs((np.angle(v, deg=True) - va_s + 180) % 360 - 180)
print(f"{mode}: {np.sum((bt == 1) & (btype == 2))} buses at a limit, "
      f"max |dVM| {dvm.max():.3e} pu at bus {int(bus[dvm.argmax(), 0])}, "
      f"max |dVA| {dva.max():.3e} deg at bus {int(bus[dva.argmax(), 0])}")
