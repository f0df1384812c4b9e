# Summarise one `pegrl trace` episode (CSV on stdin or as argument):
#   awk -F, -f scripts/trace-summary.awk trace.csv
# steps and outcome; first step in contact (|F| > 1 N); mean tracking error (how far the tip
# ended from the position the action asked for, mm) in free space and in contact; mean and
# peak |F| in contact (N); lateral distance travelled in contact (mm); steps the stall escape
# acted on a sample (the last column).
NR == 1 { next }
{
    f = sqrt($8 * $8 + $9 * $9 + $10 * $10)
    if (f > 1.0) {
        if (!first) first = $1
        nc++; fsum += f; tc += $17
        if (f > peak) peak = f
        if (px != "") travel += sqrt(($2 - px) ^ 2 + ($3 - py) ^ 2)
        px = $2; py = $3
    } else {
        nf++; tf += $17
    }
    steps = $1; outcome = $(NF - 1); sampled += $NF
}
END {
    printf "steps %d %s | first contact at step %s | tracking error free %.2f mm, contact %.2f mm | contact force mean %.1f N, peak %.1f N | lateral travel in contact %.1f mm | sampled %d steps\n",
        steps, outcome, (first ? first : "-"), (nf ? 1000 * tf / nf : 0), (nc ? 1000 * tc / nc : 0),
        (nc ? fsum / nc : 0), peak, 1000 * travel, sampled
}
