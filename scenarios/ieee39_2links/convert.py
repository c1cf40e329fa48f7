#!/usr/bin/env python3
"""Convert a neutral test grid (hvdc-mpc-grid/0: IEEE 39, IEEE 68, NPCC 140, ACTIVSg2000, ...)
to the project's grid.json, with VSC-HVDC links added.

Reproducible (standard library only; output is deterministic):
- `python3 scenarios/ieee39_2links/convert.py SHARED/grids/ieee39.json
  scenarios/ieee39_2links/grid.json` (no `--link`: the two links below, this folder's case);
- `python3 scenarios/ieee39_2links/convert.py SRC.json OUT.json [--name NAME]
  [--region-samples N] [--link ID:FROM-TO:P_MW ...]`: any neutral grid, with the links given (`--link none`
  for none), e.g. `scenarios/ieee68_3links/grid.json`.

Mapping (see docs/grid-json.md and the neutral format's README):
- branches with tap == 1 become `lines` (r, x, total charging b on the system base);
  branches with an off-nominal tap become `transformers` with `s_mva` = the system base (the
  neutral file's impedances are already on it) and `tap_pu` on the from side; no branch of
  this case has a phase shift or charging on a tapped branch (checked below);
- generators keep their file order (machine 1 = the 1000 MW equivalent at bus 39, the
  angle reference of the model); the machine at the REF bus is the slack, with its angle;
  machine data (H, X'd, Ra, D on `mbase_mva`) map one to one;
- loads map one to one; the case has no shunts.

For the other grids (not needed by IEEE 39, so its output is unchanged):
- a tapped branch with line charging b becomes a transformer plus two shunts that carry its
  charging exactly (jb/2/tap² at the from bus, jb/2 at the to bus, MATPOWER's model);
- out-of-service branches and generators are dropped;
- units without machine data (`dyn: null`) become negative loads at their P, Q (constant
  power in the power flow, constant impedance in the dynamics, as the neutral README says);
- several machines on one bus are kept, each its own classical machine (grid.json allows
  several per bus; the power flow shares the bus's reactive output among them). The
  conversion prints what it dropped;
- series capacitors (x < 0) are kept (grid.json allows a negative `x_pu`); phase shifters,
  zero-reactance branches and negative shunt conductance are refused.

The two links (from -> to, scheduled transfer from `from_bus` to `to_bus`) run in parallel
with the AC corridors between the case's weakly coupled areas: the New-York equivalent area
(buses 1-9, 39), and the southern generation area (buses 15-29, machines 33-38):
- `HVDC1` 8 -> 16, 200 MW (from the area of buses 4-8 to the central hub, bus 16);
- `HVDC2` 2 -> 26, 150 MW (parallel to the 2-25-26 corridor).
The transfers are non-zero on purpose: with a power-flow operating point, zero transfer on
every link and q_angle = 0 the rigid rotation of all machines is unobservable and the DARE
fails. The controller section is the shipped grid's (q_angle = 0). The direction matters
for the open loop: with these transfers the operating point is stable without control (no
eigenvalue of A_hat with positive real part); the opposite directions (16 -> 8, 26 -> 2)
give a saddle at +0.441 1/s, since the converters are current sources in the frame of
machine 1's EMF.
"""
import json
import sys

LINKS = [
    {"id": "HVDC1", "from_bus": 8, "to_bus": 16, "p_mw": 200.0},
    {"id": "HVDC2", "from_bus": 2, "to_bus": 26, "p_mw": 150.0},
]

CONTROLLER = {
    "dt_s": 0.02,
    "horizon": 10,
    "q_angle": 0.0,
    "q_speed": 1.0,
    "r_input": 0.1,
    "discretisation": "zoh",
    "delay": {
        "max_measurement_delay_samples": 5,
        "control_delay_samples": 0,
        "subsample_steps": 4,
        "max_lost_samples": 5,
    },
    "constraints": {
        "current_box_pu": 2.9,
        "angle_max_rad": 1.0,
        "angle_penalty": None,
        "current_polygon_facets": None,
        "voltage_polygon_facets": None,
        "voltage_penalty": None,
        "dc_power_balance": True,
    },
    "solver": {"max_iterations": None},
}


def convert(src, links=None, name=None, region_samples=None):
    if src.get("format") != "hvdc-mpc-grid/0":
        raise SystemExit(f"not a hvdc-mpc-grid/0 file: format = {src.get('format')!r}")
    buses = [{"id": b["id"], "name": b["name"], "base_kv": b["base_kv"]} for b in src["buses"]]
    bus_type = {b["id"]: b["type"] for b in src["buses"]}
    bus_angle = {b["id"]: b["va_deg"] for b in src["buses"]}
    lines, transformers, extra_shunts = [], [], []
    dropped = []
    for k, br in enumerate(src["branches"]):
        if br["status"] != 1:
            dropped.append(f"branch {br['from']}-{br['to']} (out of service)")
            continue
        if br["shift_deg"] != 0.0:
            raise SystemExit(f"branches[{k}]: phase shift {br['shift_deg']} not supported")
        if br["x"] == 0.0:
            raise SystemExit(f"branches[{k}]: zero series reactance not supported")
        if br["tap"] == 1.0:
            lines.append({"from": br["from"], "to": br["to"], "r_pu": br["r"], "x_pu": br["x"],
                          "b_pu": br["b"], "circuits": 1})
        else:
            if br["b"] != 0.0:
                half = br["b"] / 2.0 * src["base_mva"]
                extra_shunts.append({"bus": br["from"], "q_mvar": half / br["tap"] ** 2,
                                     "p_mw": 0.0})
                extra_shunts.append({"bus": br["to"], "q_mvar": half, "p_mw": 0.0})
            transformers.append({"from": br["from"], "to": br["to"], "r_pu": br["r"],
                                 "x_pu": br["x"], "s_mva": src["base_mva"], "tap_pu": br["tap"]})
    loads = [{"bus": l["bus"], "p_mw": l["p_mw"], "q_mvar": l["q_mvar"]} for l in src["loads"]]
    shunts = [{"bus": s["bus"], "q_mvar": s["b_mvar"], "p_mw": s["g_mw"]} for s in src["shunts"]]
    for s in shunts:
        if s["p_mw"] < 0.0:
            raise SystemExit(f"shunt at bus {s['bus']}: negative conductance not supported")
    shunts += extra_shunts
    generators = []
    for g in src["generators"]:
        if g["status"] != 1:
            dropped.append(f"generator {g['id']} (out of service)")
            continue
        if g["dyn"] is None:
            loads.append({"bus": g["bus"], "p_mw": -g["p_mw"], "q_mvar": -g["q_mvar"]})
            dropped.append(f"generator {g['id']} (no machine data: negative load)")
            continue
        if g["dyn"]["model"] != "classical":
            raise SystemExit(f"generator {g['id']}: not a classical machine")
        d = g["dyn"]
        gen = {"id": f"G{g['id']}", "bus": g["bus"], "s_mva": g["mbase_mva"], "h_s": d["h_s"],
               "d_pu": d["d_pu"], "xd_prime_pu": d["xd_prime"], "ra_pu": d["ra"],
               "p_mw": g["p_mw"], "v_set_pu": g["vm_set"]}
        if bus_type[g["bus"]] == "REF":
            gen["slack"] = True
            gen["angle_deg"] = bus_angle[g["bus"]]
        generators.append(gen)
    for line in dropped:
        print(f"convert: {line}", file=sys.stderr)
    links = LINKS if links is None else links
    controller = json.loads(json.dumps(CONTROLLER))
    if region_samples is not None:
        controller["solver"]["region_samples"] = region_samples
    hvdc = [{"id": l["id"], "from_bus": l["from_bus"], "to_bus": l["to_bus"],
             "i_ac_max_pu": 4.2, "u_dc_pu": 1.4, "i_dc_max_pu": 4.0, "z_r_pu": 0.0,
             "z_x_pu": 0.05, "p_mw": l["p_mw"], "q_from_mvar": 0.0, "q_to_mvar": 0.0}
            for l in links]
    if name is None:
        name = "IEEE 39-bus New England (converted from the neutral ieee39.json) with two VSC-HVDC links 8-16 and 2-26"
    return {
        "name": name,
        "system": {"base_mva": src["base_mva"], "f_hz": src["f_hz"]},
        "buses": buses,
        "lines": lines,
        "transformers": transformers,
        "loads": loads,
        "shunts": shunts,
        "generators": generators,
        "hvdc": hvdc,
        "operating_point": {"kind": "power_flow"},
        "controller": controller,
    }


def parse_link(text):
    """`ID:FROM-TO:P_MW` -> a link."""
    try:
        ident, ends, p_mw = text.split(":")
        from_bus, to_bus = ends.split("-")
        return {"id": ident, "from_bus": int(from_bus), "to_bus": int(to_bus),
                "p_mw": float(p_mw)}
    except ValueError:
        raise SystemExit(f"--link {text!r}: expected ID:FROM-TO:P_MW, e.g. HVDC1:8-16:200")


def main():
    args = sys.argv[1:]
    usage = "usage: convert.py NEUTRAL.json OUT_GRID.json [--name NAME] [--region-samples N] [--link ID:FROM-TO:P_MW ...|--link none]"
    links, name, region_samples, files = None, None, None, []
    while args:
        a = args.pop(0)
        if a == "--link" and args:
            text = args.pop(0)
            links = links or []
            if text != "none":
                links.append(parse_link(text))
        elif a == "--name" and args:
            name = args.pop(0)
        elif a == "--region-samples" and args:
            region_samples = int(args.pop(0))
        elif a.startswith("-"):
            raise SystemExit(usage)
        else:
            files.append(a)
    if len(files) != 2:
        raise SystemExit(usage)
    with open(files[0], encoding="utf-8") as f:
        src = json.load(f)
    out = json.dumps(convert(src, links, name, region_samples), indent=2) + "\n"
    with open(files[1], "w", encoding="utf-8") as f:
        f.write(out)


if __name__ == "__main__":
    main()
