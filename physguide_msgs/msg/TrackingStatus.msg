# Per-frame status of the physics tracker (and of any stage that accounts for
# an input frame without producing a motion output).

# Stamp of the input frame this status refers to.
std_msgs/Header header

# True when the simulated character followed the reference in this frame
# (tracking error below threshold, not fallen, simulation stable).
bool success

# Mean distance in metres between the simulated and the reference joint
# positions in this frame; NaN is never sent (-1 when not computed).
float64 tracking_error

# Number of times the simulation was reset (re-seeded from the reference)
# since the node started.
uint32 resets

# Short machine-readable reason code: "ok", "tracking_error", "fall",
# "unstable", "no_person", "invalid_input", "gap", ...
string reason

# Human-readable detail for logs and dashboards; may be empty.
string message
