# Classic item buffer (Weghorst, Hooper & Greenberg 1984): one Z compare.
# Keep the nearest face: write when z < Z_buffer.
.name classic
.order front_to_back
rdz zb ; step                       # read the Z_buffer word while the iterator steps z
clt c0, z, zb                       # z < Z_buffer
wrz c0 ; wri c0 ; mod c0            # conditional writes of Z_buffer, item id, modified
