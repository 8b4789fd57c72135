# Double Z item buffer, back to front: both tests reversed.
# write when z > Z_buffer AND z < previous_Z.
.name double_z_back_to_front
.order back_to_front
rdz zb ; rdp pz ; step
cgt c0, z, zb ; clt c1, z, pz
and c2, c0, c1
wrz c2 ; wri c2 ; mod c2
