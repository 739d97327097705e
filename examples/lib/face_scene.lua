-- face_scene.lua: the face demo's scene — the CC0 head, its hairstyles and the camera —
-- as a module, so that examples/face.lua (the window and the headless renders) and
-- `grsh bench face` build exactly the same thing.
--
--   package.path = 'examples/lib/?.lua;' .. package.path
--   local face = require('face_scene')
--   local hair = face.grow('bob', {length_scale = 1.2, colour = {0.5, 0.3, 0.1}})
--   local root = face.scene(hair)                        -- head + hair, turned to show the side
--   gr.render(root, 'bob.png', 400, 400, face.EYE, face.VIEW, face.UP, face.FOV,
--             face.AMBIENT, face.lights())
--
-- Each style is the seed's three script functions: `length` (theta, phi, fx, fy, fz) ->
-- length, `force` (theta, phi, fx, fy, fz, x, y, z) -> {fx, fy, fz} in object space, and
-- `clip` (theta, phi, fx, fy, fz) -> a list of planes {point, normal}; a strand is cut
-- where (x - point) . normal > 0. (theta, phi) is the follicle on the scalp ellipsoid and
-- (fx, fy, fz) its offset from the ellipsoid's centre. docs/LUA-API.md has the conventions.

local M = {}

-- The module's own folder (require passes the file's path as the chunk's second
-- argument), so the head is found wherever the script is run from.
local _, path = ...
local dir = (type(path) == 'string' and path:match('(.*/)')) or './'
M.HEAD = dir .. '../assets/head/head.obj'

-- The skull as an ellipsoid, in the head mesh's units (MakeHuman decimetres).
M.CENTRE = {0, 7.55, 0.55}
M.RADII = {0.82, 1.00, 1.06}

-- The camera and lights every view of the demo uses.
-- It looks at the middle of the head and neck (y = 7.2) from in front and a little above.
M.EYE, M.VIEW, M.UP, M.FOV = {0, 7.5, 9.0}, {0, -0.3, -9.0}, {0, 1, 0}, 27
M.AMBIENT = {0.3, 0.3, 0.3}
function M.lights()
  return {gr.light({4, 11, 9}, {0.9, 0.88, 0.85}, {1, 0, 0}),
          gr.light({-7, 6, -3}, {0.3, 0.3, 0.4}, {1, 0, 0})}
end

-- The turn about y that shows the side of the head (degrees).
M.TURN = 40
-- Follicles per unit of scalp area: about 50,000 strands, the standard groom.
M.DENSITY = 9000
-- The fraction of strands drawn while the user turns the head.
M.INTERACTIVE_DENSITY = 0.125

local CENTRE = M.CENTRE
local everything = {{0, -1000, 0}, {0, 1, 0}}  -- a plane that removes a follicle's strand

-- Follicles on the face, the neck side of the ears, or under the skull grow nothing.
local function bald(fx, fy, fz)
  return fy < -0.35 or (fz > 0.35 and fy < 0.60)
end

local function level(y) return {{0, y, 0}, {0, -1, 0}} end   -- cut everything below y

local styles = {}
M.styles = styles
M.style_names = {'long', 'bob', 'side_part', 'ponytail', 'crop'}

-- The front of the head, where a fringe grows: it is cut above the brows.
local function front(fx, fy, fz)
  return fz > 0.25 or (fz > -0.05 and math.abs(fx) < 0.6)
end

-- Long and straight: heavy hair falling past the shoulders, a fringe above the brows;
-- the hair at the temples is swept back, behind the ears.
styles.long = {
  length = function(theta, phi, fx, fy, fz) return 2.2 - 0.9 * math.max(0, fz / 1.03) end,
  force = function(theta, phi, fx, fy, fz, x, y, z)
    return {0.25 * fx, -14.0, -2.0 - 10.0 * math.max(0, fz)}
  end,
  clip = function(theta, phi, fx, fy, fz)
    if bald(fx, fy, fz) then return {everything} end
    if front(fx, fy, fz) then return {level(7.80)} end
    return {level(5.95)}
  end,
}

-- A bob: cut level with the jaw all round, with a straight fringe.
styles.bob = {
  length = function(theta, phi, fx, fy, fz) return 1.5 end,
  force = function(theta, phi, fx, fy, fz, x, y, z)
    return {0.9 * fx, -10.0, -1.0 - 6.0 * math.max(0, fz)}
  end,
  clip = function(theta, phi, fx, fy, fz)
    if bald(fx, fy, fz) then return {everything} end
    if front(fx, fy, fz) then return {level(7.78)} end
    return {{{0, 6.95, 0}, {0, -1, -0.25}}}       -- the jaw line, a little lower at the back
  end,
}

-- A side parting at x = +0.25: hair on each side is swept away from the parting line,
-- over the top and down, by a styling force that fades lower down the head.
styles.side_part = {
  length = function(theta, phi, fx, fy, fz) return 1.3 - 0.3 * math.max(0, fz / 1.03) end,
  force = function(theta, phi, fx, fy, fz, x, y, z)
    local side = (fx > 0.25) and 1 or -1
    local sweep = 6.0 * math.max(0, y - 7.4)
    return {side * sweep, -8.0, -1.5}
  end,
  clip = function(theta, phi, fx, fy, fz)
    if bald(fx, fy, fz) then return {everything} end
    return {level(6.7), {{0, 7.6, 1.25}, {0, -0.4, 1}}}  -- clear of the eyes
  end,
}

-- A ponytail: the hair is combed back over the scalp towards a hair band at the back of
-- the head (the force is the direction to the band with its part along the skull's radius
-- taken out, plus a little pressure onto the scalp); past the band they hang, gathered.
local BAND = {0, 7.45, -0.62}
styles.ponytail = {
  length = function(theta, phi, fx, fy, fz)
    local dx, dy, dz = CENTRE[1] + fx - BAND[1], CENTRE[2] + fy - BAND[2], CENTRE[3] + fz - BAND[3]
    return 1.25 * math.sqrt(dx * dx + dy * dy + dz * dz) + 1.2
  end,
  force = function(theta, phi, fx, fy, fz, x, y, z)
    local dx, dy, dz = BAND[1] - x, BAND[2] - y, BAND[3] - z
    local d = math.sqrt(dx * dx + dy * dy + dz * dz)
    -- Through the band the tail hangs, gathered towards the line below the band.
    if d < 0.2 or z < BAND[3] then return {12 * (BAND[1] - x), -16.0, 12 * (BAND[3] - 0.1 - z)} end
    local rx, ry, rz = x - CENTRE[1], y - CENTRE[2], z - CENTRE[3]
    local r = math.sqrt(rx * rx + ry * ry + rz * rz)
    rx, ry, rz = rx / r, ry / r, rz / r
    local along = dx * rx + dy * ry + dz * rz
    local tx, ty, tz = dx - along * rx, dy - along * ry, dz - along * rz
    local t = math.sqrt(tx * tx + ty * ty + tz * tz) + 1e-9
    local k = 30.0
    return {k * tx / t - 4 * rx, k * ty / t - 4 * ry - 2.0, k * tz / t - 4 * rz}
  end,
  clip = function(theta, phi, fx, fy, fz)
    if bald(fx, fy, fz) then return {everything} end
    return {level(6.0)}
  end,
}

-- A short crop: short, stiff hair that barely droops.
styles.crop = {
  length = function(theta, phi, fx, fy, fz) return 0.22 end,
  force = function(theta, phi, fx, fy, fz, x, y, z) return {0, -1.0, -0.5} end,
  clip = function(theta, phi, fx, fy, fz)
    if bald(fx, fy, fz) then return {everything} end
    return {}
  end,
  rigidity = 4.0,
}

M.colour = {0.30, 0.18, 0.09}

-- The head mesh, loaded once. Fails at once, naming the file, when it is missing.
local head
function M.head()
  if head then return head end
  local f = io.open(M.HEAD, 'r')
  if not f then
    error(('the face demo needs the head mesh %s, which is missing (it ships with grsh under ' ..
           'examples/assets/head/)'):format(M.HEAD), 2)
  end
  f:close()
  -- Smooth: the head is a subdivision-style mesh without vertex normals, and face
  -- normals show its facets and a light/dark seam down the face.
  head = gr.mesh('head', M.HEAD, {smooth = true})
  head:set_material(gr.material({0.85, 0.64, 0.52}, {0.15, 0.12, 0.10}, 12))
  return head
end

-- Grows one style's hair. options: length_scale (default 1), colour, density.
function M.grow(name, options)
  local s = styles[name]
  if not s then error(('no hairstyle called %q'):format(tostring(name)), 2) end
  options = options or {}
  local scale = options.length_scale or 1.0
  return gr.hair('hair', {
    centre = CENTRE, radii = M.RADII, density = options.density or M.DENSITY, segments = 16,
    length = function(...) return s.length(...) * scale end,
    force = s.force, clip = s.clip, rigidity = s.rigidity or 1.0,
    pore_angle = 25, colour = options.colour or M.colour, alpha = 0.6, radius = 0.004, seed = 5,
    -- Optional groom keys a style may add (none of the five styles above does).
    modifiers = s.modifiers, volume = s.volume, lift = s.lift, guides = s.guides,
  })
end

-- The head with `hair`, turned by `turn` degrees about the skull's vertical axis (default
-- M.TURN), then by the arcball's rotation (an axis {x, y, z} and degrees), about the skull's
-- centre. Each transform sits on its own node, so the script's era does not matter.
-- Returns the scene's root and the arcball's node: an interactive script turns the scene by
-- `ball:reset_transform(); ball:rotate(axis, degrees)` on that node, without new nodes.
function M.scene(hair, turn, axis, degrees)
  local root = gr.node('face')
  root:add_child(M.head())
  root:add_child(hair)
  local c = CENTRE
  local back = gr.node('to_centre')      -- skull centre to the origin
  back:translate(-c[1], -c[2], -c[3])
  back:add_child(root)
  local base = gr.node('turn')
  base:rotate('y', turn or M.TURN)
  base:add_child(back)
  local ball = gr.node('arcball')
  if degrees and degrees ~= 0 then ball:rotate(axis, degrees) end
  ball:add_child(base)
  local out = gr.node('from_centre')
  out:translate(c[1], c[2], c[3])
  out:add_child(ball)
  return out, ball
end

return M
