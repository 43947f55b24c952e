// common.glsl: prepended by svgshade.raster.gl to every shader (after #version, #extension, #define).
// Shared constants and helpers; the formulas are those of docs/architecture.md.

#define TILE 16
// Flat invocation index of a 1D dispatch folded into y by gl.groups_1d (past 65535 workgroups).
#define GLOBAL_INDEX_1D (gl_GlobalInvocationID.y * gl_NumWorkGroups.x * gl_WorkGroupSize.x + gl_GlobalInvocationID.x)
