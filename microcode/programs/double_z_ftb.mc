# Double Z item buffer, front to back (Uselton 1991):
# write when z < Z_buffer AND z > previous_Z.
.name double_z_front_to_back
.order front_to_back
rdz zb ; rdp pz ; step              # both Z words are read in parallel (separate arrays)
clt c0, z, zb ; cgt c1, z, pz       # the two compares in parallel
and c2, c0, c1                      # the AND gate
wrz c2 ; wri c2 ; mod c2
