"""Independent reference power flows for case14 and case118, whose stored VM/VA (the IEEE
Common Data Format solutions, rounded to 3 and 2 decimals) MATPOWER's own Newton power flow
does not reproduce (max |dVM| 1.33e-3 pu at bus 4 of case14, 1.73e-2 pu at bus 30 of
case118, the same as this project's power flow).

Made with PYPOWER 5.1.21 (pip install pypower numpy scipy), runpf with ENFORCE_Q_LIMS=0
(MATPOWER's default). PYPOWER's case14/case118 carry the same bus, gen and branch data as
the .m files here except RATE_A (9900 there, 0 here; ratings do not enter the power flow).
Run: python3 pypower_reference.py   (writes pypower_case14.csv, pypower_case118.csv)
"""
from pypower.api import case14, case118, runpf, ppoption

for name, case in [("case14", case14()), ("case118", case118())]:
    result, ok = runpf(case, ppoption(VERBOSE=0, OUT_ALL=0, ENFORCE_Q_LIMS=0))
    assert ok
    with open(f"pypower_{name}.csv", "w") as f:
        f.write("bus,vm_pu,va_deg\n")
        for row in result["bus"]:
            f.write(f"{int(row[0])},{float(row[7])!r},{float(row[8])!r}\n")
