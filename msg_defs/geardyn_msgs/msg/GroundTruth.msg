# What the model actually did during one block, beside the signals, so that condition-monitoring
# algorithms can be scored against the truth. Values are those at the block's first sample
# (header.stamp).
#
# Teeth are numbered 0 .. z - 1 on each gear in the order they come into mesh; tooth 0 of both
# is the pair that enters contact (point A) at the start of mesh cycle 0. The pair entering at
# the start of cycle E is pinion tooth E mod z_p and gear tooth E mod z_g.

std_msgs/Header header
uint64 sequence                         # block number, as on the signal topics
uint64 mesh_cycle                       # mesh cycles since the start of the run
uint32 hunting_period                   # cycles before the same two teeth meet again: lcm(z_p, z_g)
int32[] pinion_teeth_in_contact         # the pairs in contact (carrying load), oldest first
int32[] gear_teeth_in_contact           # same order
float64[] pair_normal_loads             # [N], same order
float64 mesh_stiffness                  # [N/m], sum over the pairs in contact
float64 static_transmission_error       # [m], of the static loaded contact analysis
string contact_model                    # nonlinear (unilateral contact with backlash) or linear
float64 separation_fraction             # of the block's samples with the teeth separated (free flight)
float64 back_contact_fraction           # of the block's samples with the coast flanks in contact
uint32 impacts                          # flanks striking after free flight during the block
Fault[] faults                          # in force (empty: a healthy gearbox)
