-- grsh example: the CC0 head with long hair, grown from the seed's three script
-- functions (length, force field, clipping planes) and ray traced.
--   grsh -s 4 examples/scenes/hairy-head.lua     (writes hairy-head.png)

local skin = gr.material({0.85, 0.64, 0.52}, {0.15, 0.12, 0.10}, 12)

-- The skull, as an ellipsoid in the head mesh's units (MakeHuman decimetres).
local centre = {0, 7.55, 0.55}
local radii = {0.82, 1.00, 1.06}

-- Length: long at the back, shorter towards the face.
function hair_length(theta, phi, fx, fy, fz)
  return 1.5 - 0.6 * math.max(0, fz / 1.03)
end

-- Force: gravity, plus a sweep back and away from the face.
function hair_force(theta, phi, fx, fy, fz, x, y, z)
  return {0.8 * fx, -9.0, -1.5}
end

-- Clipping planes are per follicle, in the hair node's object space; each plane cuts
-- away the side its normal points to, and a follicle on a cut side grows nothing.
local everything = {{0, -1000, 0}, {0, 1, 0}}
function hair_clip(theta, phi, fx, fy, fz)
  if fy < -0.35 then return {everything} end                   -- below the ears: bald
  if fz > 0.35 and fy < 0.60 then return {everything} end      -- the face
  if fz > 0.2 then
    return {{{0, 7.78, 0}, {0, -1, 0}}}                          -- a fringe at the brows
  end
  return {{{0, 6.55, 0}, {0, -1, 0}}}                            -- the rest at the shoulders
end

local root = gr.node('root')
local head = gr.mesh('head', '../assets/head/head.obj')
head:set_material(skin)
root:add_child(head)

local hair = gr.hair('hair', {
  centre = centre, radii = radii, density = 9000, segments = 16,
  length = hair_length, force = hair_force, clip = hair_clip,
  rigidity = 1.0, pore_angle = 25, colour = {0.28, 0.16, 0.08}, radius = 0.004, seed = 3,
})
root:add_child(hair)

local turn = gr.node('turn')
turn:add_child(root)
turn:rotate('y', 35)

gr.render(turn, 'hairy-head.png', 480, 480,
          {0, 7.3, 7.5}, {0, -0.05, -1}, {0, 1, 0}, 30,
          {0.3, 0.3, 0.3},
          {gr.light({4, 11, 9}, {0.9, 0.88, 0.85}, {1, 0, 0}),
           gr.light({-6, 8, -4}, {0.35, 0.35, 0.45}, {1, 0, 0})})
