#!/usr/bin/env bash
# Peer run: OpenFOAM interFoam (MULES) on keyhole's dam-break case — the Martin & Moyce (1952)
# column a = 57.15 mm wide and 2a tall in a closed 5a x 2.5a box (walls all round), water/air
# (1000/1.2 kg/m3, 1e-3/1.8e-5 Pa s, sigma = 0.0728 N/m), g = 9.81 m/s2, 2D with N cells across a
# (5N x 2.5N), max Courant 0.5 as keyhole's case — and the surge front Z = x/a (the largest x of
# the alpha = 0.5 crossing along the bottom row, linear between cell centres, as keyhole reads it)
# at T = t sqrt(2g/a) of the published table, with the relative difference to it.
# Usage: openfoam-dambreak.sh [N]  (default 32). Needs Debian's openfoam (../../../shared/peers/install.sh).
set -euo pipefail
N=${1:-32}
here=$(cd "$(dirname "$0")" && pwd)
table="$here/../../../shared/reference-data/martin-moyce-1952.csv"
work=$(mktemp -d /tmp/of-dambreak.XXXXXX)
trap 'rm -rf "$work"' EXIT
mkdir -p "$work"/{0,constant,system}
cd "$work"
a=0.05715
python3 - "$N" "$a" <<'P'
import sys
n, a = int(sys.argv[1]), float(sys.argv[2])
nx, ny = 5 * n, 5 * n // 2
h = a / n
lx, ly = 5 * a, ny * h
head = lambda cls, obj: f"FoamFile\n{{\n    version 2.0;\n    format ascii;\n    class {cls};\n    object {obj};\n}}\n"
open("system/blockMeshDict", "w").write(head("dictionary", "blockMeshDict") + f"""
vertices ((0 0 0) ({lx} 0 0) ({lx} {ly} 0) (0 {ly} 0) (0 0 {h}) ({lx} 0 {h}) ({lx} {ly} {h}) (0 {ly} {h}));
blocks (hex (0 1 2 3 4 5 6 7) ({nx} {ny} 1) simpleGrading (1 1 1));
boundary
(
    walls {{ type wall; faces ((0 4 7 3) (1 2 6 5) (0 1 5 4) (3 7 6 2)); }}
    frontAndBack {{ type empty; faces ((0 3 2 1) (4 5 6 7)); }}
);
""")
# T = t sqrt(2g/a): write every 0.05 in T up to 3.2
scale = (2 * 9.81 / a) ** 0.5
t_end = 3.2 / scale
open("system/controlDict", "w").write(head("dictionary", "controlDict") + f"""
application interFoam; startFrom startTime; startTime 0; stopAt endTime; endTime {t_end};
deltaT 1e-5; writeControl adjustable; writeInterval {0.05 / scale}; purgeWrite 0;
writeFormat ascii; writePrecision 8; writeCompression off; timeFormat general; timePrecision 8;
runTimeModifiable no; adjustTimeStep yes; maxCo 0.5; maxAlphaCo 0.5; maxDeltaT 1e-3;
""")
open("system/fvSchemes", "w").write(head("dictionary", "fvSchemes") + """
ddtSchemes { default Euler; }
gradSchemes { default Gauss linear; }
divSchemes { div(rhoPhi,U) Gauss linearUpwind grad(U); div(phi,alpha) Gauss vanLeer; div(phirb,alpha) Gauss linear; div(((rho*nuEff)*dev2(T(grad(U))))) Gauss linear; }
laplacianSchemes { default Gauss linear corrected; }
interpolationSchemes { default linear; }
snGradSchemes { default corrected; }
""")
open("system/fvSolution", "w").write(head("dictionary", "fvSolution") + """
solvers
{
    "alpha.water.*" { nAlphaCorr 2; nAlphaSubCycles 1; cAlpha 1; MULESCorr yes; nLimiterIter 3; solver smoothSolver; smoother symGaussSeidel; tolerance 1e-8; relTol 0; }
    "pcorr.*" { solver PCG; preconditioner DIC; tolerance 1e-5; relTol 0; }
    p_rgh { solver PCG; preconditioner DIC; tolerance 1e-07; relTol 0.05; }
    p_rghFinal { $p_rgh; relTol 0; }
    U { solver smoothSolver; smoother symGaussSeidel; tolerance 1e-06; relTol 0; }
}
PIMPLE { momentumPredictor no; nOuterCorrectors 1; nCorrectors 3; nNonOrthogonalCorrectors 0; pRefCell 0; pRefValue 0; }
relaxationFactors { equations { ".*" 1; } }
""")
open("system/setFieldsDict", "w").write(head("dictionary", "setFieldsDict") + f"""
defaultFieldValues (volScalarFieldValue alpha.water 0);
regions (boxToCell {{ box (0 0 -1) ({a} {2 * a} 1); fieldValues (volScalarFieldValue alpha.water 1); }});
""")
open("constant/transportProperties", "w").write(head("dictionary", "transportProperties") + """
phases (water air);
water { transportModel Newtonian; nu 1e-06; rho 1000; }
air { transportModel Newtonian; nu 1.5e-05; rho 1.2; }
sigma 0.0728;
""")
open("constant/momentumTransport", "w").write(head("dictionary", "momentumTransport") + "simulationType laminar;\n")
open("constant/turbulenceProperties", "w").write(head("dictionary", "turbulenceProperties") + "simulationType laminar;\n")
open("constant/g", "w").write(head("uniformDimensionedVectorField", "g") + "dimensions [0 1 -2 0 0 0 0];\nvalue (0 -9.81 0);\n")
bc = lambda wall: f"boundaryField\n{{\n    walls {{ {wall} }}\n    frontAndBack {{ type empty; }}\n}}\n"
open("0/U", "w").write(head("volVectorField", "U") + "dimensions [0 1 -1 0 0 0 0];\ninternalField uniform (0 0 0);\n" + bc("type noSlip;"))
open("0/p_rgh", "w").write(head("volScalarField", "p_rgh") + "dimensions [1 -1 -2 0 0 0 0];\ninternalField uniform 0;\n" + bc("type fixedFluxPressure; value uniform 0;"))
open("0/alpha.water", "w").write(head("volScalarField", "alpha.water") + "dimensions [0 0 0 0 0 0 0];\ninternalField uniform 0;\n" + bc("type zeroGradient;"))
P
set +u; source /usr/share/openfoam/etc/bashrc >/dev/null 2>&1 || true; set -u
blockMesh > log.blockMesh 2>&1 || { tail -20 log.blockMesh; exit 1; }
setFields > log.setFields 2>&1 || { tail -20 log.setFields; exit 1; }
start=$(date +%s.%N)
interFoam > log.solver 2>&1 || { tail -30 log.solver; exit 1; }
end=$(date +%s.%N)
python3 - "$N" "$a" "$start" "$end" "$table" <<'P'
import glob, os, re, sys
n, a, s, e, table = int(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4]), sys.argv[5]
nx, h = 5 * n, a / n
scale = (2 * 9.81 / a) ** 0.5
def bottom_row(path):
    t = open(path).read()
    m = re.search(r"internalField\s+nonuniform\s+List<scalar>\s*(\d+)\s*\(", t)
    if not m:
        return None
    return [float(v) for v in t[m.end():].split(")")[0].split()[:nx]]
def front(row):
    x = 0.0
    for i, v in enumerate(row):
        if v >= 0.5:
            x = (i + 0.5) * h
            if i + 1 < len(row) and row[i + 1] < 0.5:
                x += (v - 0.5) / (v - row[i + 1]) * h
    return x
series = []
for d in glob.glob("[0-9]*"):
    try:
        t = float(d)
    except ValueError:
        continue
    if t == 0 or not os.path.exists(f"{d}/alpha.water"):
        continue
    row = bottom_row(f"{d}/alpha.water")
    if row:
        series.append((t * scale, front(row) / a))
series.sort()
ref = [tuple(map(float, l.split(","))) for l in open(table) if l[0].isdigit()]
def at(T):
    for (t0, z0), (t1, z1) in zip(series, series[1:]):
        if t0 <= T <= t1:
            return z0 + (z1 - z0) * (T - t0) / (t1 - t0)
    return float("nan")
steps = len(re.findall(r"^Time = ", open("log.solver").read(), flags=re.M))
print(f"interFoam dam break, a/h = {n}: cells={nx * (5 * n // 2)} steps={steps} wall_s={e - s:.1f}")
print("T,Z_experiment,Z_interFoam,relative_difference")
for T, Z in ref:
    if 0 < T <= 2.5:
        z = at(T)
        print(f"{T:.2f},{Z:.2f},{z:.3f},{(z - Z) / Z:+.3f}")
P
