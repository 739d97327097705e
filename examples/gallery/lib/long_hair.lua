-- Shared by the gallery scripts: the CC0 head and a long, straight hairstyle made of the
-- seed's three functions. `scene(options)` returns a root node; `options` go into the
-- gr.hair parameter table (e.g. collision = false, blend = false).
local M = {}

M.centre = {0, 7.55, 0.55}
M.radii = {0.82, 1.00, 1.06}

function M.length(theta, phi, fx, fy, fz)
  return 2.1 - 0.9 * math.max(0, fz / 1.03)
end

-- Heavy gravity and a push back from the face: long hair falls straight down over the
-- back and sides of the head, so without collision it passes through the skull.
function M.force(theta, phi, fx, fy, fz, x, y, z)
  return {0.2 * fx, -14.0, -2.0}
end

local everything = {{0, -1000, 0}, {0, 1, 0}}
function M.clip(theta, phi, fx, fy, fz)
  if fy < -0.35 then return {everything} end               -- below the ears: bald
  if fz > 0.35 and fy < 0.60 then return {everything} end  -- the face
  if fz > 0.25 then return {{{0, 7.8, 0}, {0, -1, 0}}} end  -- a fringe above the brows
  return {{{0, 5.9, 0}, {0, -1, 0}}}                        -- the rest level with the chin
end

function M.scene(options)
  local params = {
    centre = M.centre, radii = M.radii, density = 9000, segments = 16,
    length = M.length, force = M.force, clip = M.clip,
    rigidity = 1.0, pore_angle = 25, colour = {0.30, 0.18, 0.09}, alpha = 0.6,
    radius = 0.004, seed = 5,
  }
  for k, v in pairs(options or {}) do params[k] = v end
  local skin = gr.material({0.85, 0.64, 0.52}, {0.15, 0.12, 0.10}, 12)
  local root = gr.node('root')
  local head = gr.mesh('head', '../assets/head/head.obj')
  head:set_material(skin)
  root:add_child(head)
  root:add_child(gr.hair('hair', params))
  local turn = gr.node('turn')
  turn:add_child(root)
  turn:rotate('y', 50)
  return turn
end

function M.render(root, file)
  gr.render(root, file, 400, 400,
            {0, 7.0, 8.5}, {0, -0.05, -1}, {0, 1, 0}, 32,
            {0.3, 0.3, 0.3},
            {gr.light({4, 11, 9}, {0.9, 0.88, 0.85}, {1, 0, 0})})
end

return M
