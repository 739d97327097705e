-- face.lua: the seed's face demo — the CC0 head with hair, in several styles, each made
-- of the seed's three functions (length, force field, clipping planes).
--
--   grsh examples/face.lua --headless     renders every style to face-<style>.png
--
-- The interactive window (arcball, Hair Lighting and Ray Trace buttons, Style menu,
-- Colour and Length dialogs) needs grsh's UI module; where it is missing, or with no
-- display, or with --headless, the script renders each style instead of failing.

local here = (arg and arg[0] or 'face.lua'):match('(.*/)') or './'
local HEAD = here .. 'assets/head/head.obj'

-- The skull as an ellipsoid, in the head mesh's units (MakeHuman decimetres).
local CENTRE = {0, 7.55, 0.55}
local RADII = {0.82, 1.00, 1.06}

local everything = {{0, -1000, 0}, {0, 1, 0}}  -- a plane that removes a follicle's strand

-- Follicles on the face, the neck side of the ears, or under the skull grow nothing.
local function bald(fx, fy, fz)
  return fy < -0.35 or (fz > 0.35 and fy < 0.60)
end

local function level(y) return {{0, y, 0}, {0, -1, 0}} end   -- cut everything below y

styles = {}
style_names = {'long', 'bob', 'side_part', 'ponytail', 'crop'}

-- Long and straight: heavy hair falling to the shoulders, a fringe above the brows.
styles.long = {
  length = function(theta, phi, fx, fy, fz) return 2.2 - 0.9 * math.max(0, fz / 1.03) end,
  force = function(theta, phi, fx, fy, fz, x, y, z) return {0.25 * fx, -14.0, -2.0} end,
  clip = function(theta, phi, fx, fy, fz)
    if bald(fx, fy, fz) then return {everything} end
    if fz > 0.25 then return {level(7.80)} end
    return {level(5.95)}
  end,
}

-- A bob: cut level with the jaw all round, with a straight fringe.
styles.bob = {
  length = function(theta, phi, fx, fy, fz) return 1.5 end,
  force = function(theta, phi, fx, fy, fz, x, y, z) return {0.9 * fx, -10.0, -1.0} end,
  clip = function(theta, phi, fx, fy, fz)
    if bald(fx, fy, fz) then return {everything} end
    if fz > 0.25 then return {level(7.78)} end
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

-- A ponytail: a hair band at the back of the head pulls the strands towards it; past
-- the band they hang down.
local BAND = {0, 7.55, -0.55}
styles.ponytail = {
  length = function(theta, phi, fx, fy, fz)
    local dx, dy, dz = CENTRE[1] + fx - BAND[1], CENTRE[2] + fy - BAND[2], CENTRE[3] + fz - BAND[3]
    return math.sqrt(dx * dx + dy * dy + dz * dz) + 1.0
  end,
  force = function(theta, phi, fx, fy, fz, x, y, z)
    local dx, dy, dz = BAND[1] - x, BAND[2] - y, BAND[3] - z
    local d = math.sqrt(dx * dx + dy * dy + dz * dz)
    if d > 0.12 and z > BAND[3] - 0.05 then
      local k = 40.0 / d
      return {k * dx, k * dy - 2.0, k * dz}
    end
    return {0, -16.0, -1.0}
  end,
  clip = function(theta, phi, fx, fy, fz)
    if bald(fx, fy, fz) then return {everything} end
    return {level(6.2)}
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

hair_colour = {0.30, 0.18, 0.09}
length_scale = 1.0

-- The scene for one style: the head, the hair, a turn to show the side.
function make_scene(name, options)
  local s = styles[name]
  options = options or {}
  local skin = gr.material({0.85, 0.64, 0.52}, {0.15, 0.12, 0.10}, 12)
  local root = gr.node('face')
  local head = gr.mesh('head', HEAD)
  head:set_material(skin)
  root:add_child(head)
  local scale = options.length_scale or length_scale
  local hair = gr.hair('hair', {
    centre = CENTRE, radii = RADII, density = options.density or 9000, segments = 16,
    length = function(...) return s.length(...) * scale end,
    force = s.force, clip = s.clip, rigidity = s.rigidity or 1.0,
    pore_angle = 25, colour = options.colour or hair_colour, alpha = 0.6, radius = 0.004, seed = 5,
  })
  root:add_child(hair)
  local turn = gr.node('turn')
  turn:add_child(root)
  turn:rotate('y', options.turn or 40)
  return turn
end

function render_style(name, file)
  gr.render(make_scene(name), file, 400, 400,
            {0, 7.0, 8.5}, {0, -0.05, -1}, {0, 1, 0}, 32,
            {0.3, 0.3, 0.3},
            {gr.light({4, 11, 9}, {0.9, 0.88, 0.85}, {1, 0, 0}),
             gr.light({-7, 6, -3}, {0.3, 0.3, 0.4}, {1, 0, 0})})
end

local headless = (arg and arg[1] == '--headless') or rawget(gr, 'ui') == nil or os.getenv('DISPLAY') == nil
if headless then
  for _, name in ipairs(style_names) do
    render_style(name, 'face-' .. name .. '.png')
  end
end
