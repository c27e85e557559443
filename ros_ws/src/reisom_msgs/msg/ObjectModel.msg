# The manipulated object's model. Frame: header.frame_id is the object frame ("object" by default). Units: m.
# Published reliable + transient local so late subscribers get it.
std_msgs/Header header
string object_id
shape_msgs/Mesh mesh         # watertight triangle mesh in the object frame, m (empty if only mesh_uri is given)
float32[] vertex_colors      # per-vertex RGB 0..1, len = 3 * vertices (empty if none)
string mesh_uri              # optional file:// URI of the source mesh
float64 scale                # scale already applied to the mesh (1.0 = metric source)
string source                # "user_mesh", "tsdf_fusion", "hi3dgen", "amodal3r", "synth:..."
