brickray_add_shader(page_traverse page_traverse.comp kPageTraverseSpv)
brickray_add_shader(raycast raycast.comp kRaycastSpv)
brickray_add_shader(fuse fuse.comp kFuseSpv)
brickray_add_shader(raycast_mesh raycast.comp kRaycastMeshSpv -DBRICKRAY_MESH)
brickray_add_shader(fuse_mesh fuse.comp kFuseMeshSpv -DBRICKRAY_MESH)
# Hybrid rendering: meshes rasterised into depth-peeled layers.
brickray_add_shader(mesh_vert mesh.vert kMeshVertSpv)
brickray_add_shader(mesh_frag mesh.frag kMeshFragSpv)
# The dense single-texture baseline of `brickray bench render` (benchmark only).
brickray_add_shader(raycast_dense_baseline raycast.comp kRaycastDenseBaselineSpv
  -DBRICKRAY_DENSE_BASELINE)
# The bare-fetch ceiling of `brickray bench render` (benchmark only).
brickray_add_shader(bare_fetch bare_fetch.comp kBareFetchSpv)

get_property(_spirv GLOBAL PROPERTY BRICKRAY_SPIRV)
add_custom_target(brickray_shaders ALL DEPENDS ${_spirv})

if(BRICKRAY_BUILD_TESTS)
  get_property(_files GLOBAL PROPERTY BRICKRAY_SPIRV_FILES)
  foreach(_f ${_files})
    get_filename_component(_n ${_f} NAME_WE)
    add_test(NAME spirv_val_${_n} COMMAND ${SPIRV_VAL} --target-env vulkan1.2 ${_f})
  endforeach()
endif()
