# Compiles GLSL compute shaders at build time with glslangValidator into (a) a C header holding
# the SPIR-V words (embedded in the binary) and (b) a .spv file, validated by spirv-val before
# the header is written (glslang 11 can emit invalid code that some drivers run anyway: e.g. a
# constant of && / || first used inside a branch does not dominate its later uses).
find_package(Vulkan REQUIRED COMPONENTS glslangValidator)
find_program(SPIRV_VAL spirv-val REQUIRED)
set(BRICKRAY_SHADER_OUT ${CMAKE_BINARY_DIR}/shaders)
file(MAKE_DIRECTORY ${BRICKRAY_SHADER_OUT})

# brickray_add_shader(<name> <source> <C array name> [glslang flags, e.g. -DNAME])
function(brickray_add_shader NAME SRC VARNAME)
  set(src ${CMAKE_SOURCE_DIR}/shaders/${SRC})
  set(hdr ${BRICKRAY_SHADER_OUT}/${NAME}.spv.h)
  set(spv ${BRICKRAY_SHADER_OUT}/${NAME}.spv)
  add_custom_command(OUTPUT ${hdr} ${spv}
    COMMAND Vulkan::glslangValidator -V --target-env vulkan1.2 --quiet
            --depfile ${spv}.d ${ARGN} -o ${spv} ${src}
    COMMAND ${SPIRV_VAL} --target-env vulkan1.2 ${spv}
    COMMAND Vulkan::glslangValidator -V --target-env vulkan1.2 --quiet --vn ${VARNAME}
            ${ARGN} -o ${hdr} ${src}
    DEPENDS ${src} ${CMAKE_SOURCE_DIR}/shaders/include/paging_layout.h
            ${CMAKE_SOURCE_DIR}/shaders/include/render_layout.h
            ${CMAKE_SOURCE_DIR}/shaders/include/traversal.glsl
            ${CMAKE_SOURCE_DIR}/shaders/include/descent.glsl
            ${CMAKE_SOURCE_DIR}/shaders/include/classify.glsl
            ${CMAKE_SOURCE_DIR}/shaders/include/cells.glsl
    DEPFILE ${spv}.d
    COMMENT "glslangValidator ${NAME}" VERBATIM)
  set_property(GLOBAL APPEND PROPERTY BRICKRAY_SPIRV ${hdr})
  set_property(GLOBAL APPEND PROPERTY BRICKRAY_SPIRV_FILES ${spv})
endfunction()
