-- face_scene.lua: the face demo's scene — the CC0 head, its hairstyles and the camera —
-- as a module, so that examples/face.lua (the window and the headless renders) and
-- `grsh bench face` build exactly the same thing.
--
--   package.path = 'examples/lib/?.lua;' .. package.path
--   local face = require('face_scene')
--   local hair, parts = face.grow('bob', {length_scale = 1.2, colour = {0.5, 0.3, 0.1}})
--   local root = face.scene({hair, table.unpack(parts)}) -- head + hair, turned to show the side
--   gr.render(root, 'bob.png', 400, 400, face.EYE, face.VIEW, face.UP, face.FOV,
--             face.AMBIENT, face.lights())
--
-- The demo shows six styles (M.style_names: long, wavy, curly, bob, ponytail, crop), each
-- grown from the head mesh: a `mask` (x, y, z, u, v) -> weight chooses the hairline, the
-- head is the collider, and modifiers (clump, wave, curl, frizz, taper, trim, flyaway,
-- colour_variation) shape the strands. The seed's five styles stay as seed_long,
-- seed_bob, seed_side_part, seed_ponytail and seed_crop (M.seed_style_names): each is the
-- seed's three script functions on the scalp ellipsoid, `length` (theta, phi, fx, fy, fz)
-- -> length, `force` (theta, phi, fx, fy, fz, x, y, z) -> {fx, fy, fz} in object space,
-- and `clip` (theta, phi, fx, fy, fz) -> a list of planes {point, normal}; a strand is cut
-- where (x - point) . normal > 0. (theta, phi) is the follicle's direction on the scalp
-- ellipsoid and (fx, fy, fz) its offset from the ellipsoid's centre. A style is a table
-- of gr.hair keys (length, force, clip, mask, rigidity, modifiers, volume, lift, guides,
-- pore_angle, segments, density) and may add `parts`, a function of the grow options
-- returning more nodes (the ponytail's tail and tie). docs/LUA-API.md has the conventions.

local M = {}

-- The module's own folder (require passes the file's path as the chunk's second
-- argument), so the head is found wherever the script is run from.
local _, path = ...
local dir = (type(path) == 'string' and path:match('(.*/)')) or './'
M.HEAD = dir .. '../assets/head/head.obj'
M.TIE_OBJ = dir .. '../assets/tie.obj'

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
local styles = {}
M.styles = styles
M.style_names = {'long', 'wavy', 'curly', 'bob', 'ponytail', 'crop'}
M.seed_style_names = {'seed_long', 'seed_bob', 'seed_side_part', 'seed_ponytail', 'seed_crop'}

local everything = {{0, -1000, 0}, {0, 1, 0}}  -- a plane that removes a follicle's strand

-- The seed's styles ----------------------------------------------------------------

-- Follicles on the face, the neck side of the ears, or under the skull grow nothing.
local function bald(fx, fy, fz)
  return fy < -0.35 or (fz > 0.35 and fy < 0.60)
end

local function level(y) return {{0, y, 0}, {0, -1, 0}} end   -- cut everything below y


-- The front of the head, where a fringe grows: it is cut above the brows.
local function front(fx, fy, fz)
  return fz > 0.25 or (fz > -0.05 and math.abs(fx) < 0.6)
end

-- Long and straight: heavy hair falling past the shoulders, a fringe above the brows;
-- the hair at the temples is swept back, behind the ears.
styles.seed_long = {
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
styles.seed_bob = {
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
styles.seed_side_part = {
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
styles.seed_ponytail = {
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
styles.seed_crop = {
  length = function(theta, phi, fx, fy, fz) return 0.22 end,
  force = function(theta, phi, fx, fy, fz, x, y, z) return {0, -1.0, -0.5} end,
  clip = function(theta, phi, fx, fy, fz)
    if bald(fx, fy, fz) then return {everything} end
    return {}
  end,
  rigidity = 4.0,
}


-- The demo's styles --------------------------------------------------------------------
--
-- They grow from the head mesh itself: a mask chooses the hairline, the head keeps the
-- strands out (the mesh collider), the length function shapes the ends (trim roughens
-- them) and modifiers add what makes hair look like hair: clumps, waves or curls,
-- thinner tips, strays and a little colour from strand to strand.

-- The hairline: the lowest height (y) at which hair grows, by azimuth about the skull's
-- vertical axis (degrees from the front, on either side). It recedes at the temples,
-- comes down in front of the ear as a sideburn, goes over the ear (x ≈ 0.8, y 6.9–7.65,
-- azimuth 86°–105°) and down to the nape.
local HAIRLINE = {
  {0, 8.10}, {20, 8.06}, {35, 7.92}, {50, 7.80}, {62, 7.62}, {70, 7.42}, {80, 7.42},
  {87, 7.74}, {106, 7.74}, {118, 7.25}, {140, 7.00}, {180, 6.94},
}
M.HAIRLINE = HAIRLINE

-- Piecewise linear interpolation in a table of {x, y} rows sorted by x.
local function interpolate(rows, x)
  if x <= rows[1][1] then return rows[1][2] end
  for i = 2, #rows do
    local a, b = rows[i - 1], rows[i]
    if x <= b[1] then return a[2] + (b[2] - a[2]) * (x - a[1]) / (b[1] - a[1]) end
  end
  return rows[#rows][2]
end
M.interpolate = interpolate

-- The azimuth of a point about the skull's vertical axis, degrees from the front (+z),
-- 0 to 180 on either side.
local function azimuth(fx, fz) return math.deg(math.atan(math.abs(fx), fz)) end
M.azimuth = azimuth

-- The mask (x, y, z, u, v) -> weight: 1 above the hairline, fading to 0 over the 0.1
-- below it, so the hairline thins out as a real one does instead of ending in a line.
function M.scalp_mask(x, y, z)
  local h = y - interpolate(HAIRLINE, azimuth(x - CENTRE[1], z - CENTRE[3]))
  return math.min(1, math.max(0, h / 0.1 + 1))
end

local function clamp(x, a, b) return math.min(b, math.max(a, x)) end

-- The height of a follicle above the skull's equator, as a fraction of the skull's
-- height (1 at the crown).
local function up(fy) return fy / M.RADII[2] end

-- How much longer than its drop to the ends a strand must be: strands from the top
-- go out over the skull before they fall.
local function over(fy) return 0.55 * math.max(0, up(fy)) ^ 2 end

-- The length of a strand whose ends lie at the heights `ends` (by azimuth): its drop
-- to them and what it needs to go over the skull first; never less than a short hair's,
-- for the follicles below the ends (the nape under a bob).
local function reach(fx, fy, fz, ends, extra)
  return math.max(0.1, CENTRE[2] + fy - interpolate(ends, azimuth(fx, fz)) + over(fy) + (extra or 0))
end

-- The side of the parting at x = `part` a follicle is on (-1 or 1).
local function side(fx, part) return (fx >= part) and 1 or -1 end

-- The force of a style that frames the face: gravity `g`, hair on each side of the
-- parting at x = `part` pushed away from it over the top of the head, and hair in front
-- of the ears pushed out to the sides (and a little back) until it clears the face, so
-- that it falls beside the face instead of over it.
local function frame_face(fx, part, x, y, z, g, back)
  local top = math.max(0, y - 7.6)
  local front = clamp((z - 0.5) / 0.3, 0, 1) * clamp((y - 6.9) / 0.2, 0, 1)
  local inside = math.max(0, 0.85 - math.abs(x - CENTRE[1]))
  return {side(fx, part) * (8.0 * top + 40.0 * front * inside), -g, -1.0 - 3.0 * top - back * front}
end

-- Long and straight, parted in the middle: heavy hair falling to the shoulders, longest
-- at the back, framing the face in front; the front is swept back past the temples.
local LONG_END = {{0, 5.85}, {60, 5.7}, {120, 5.55}, {180, 5.45}}
styles.long = {
  mask = M.scalp_mask,
  length = function(theta, phi, fx, fy, fz)
    return reach(fx, fy, fz, LONG_END)
  end,
  force = function(theta, phi, fx, fy, fz, x, y, z)
    return frame_face(fx, 0, x, y, z, 12.0, 6.0)
  end,
  volume = 0.12, lift = 0.25, pore_angle = 20,
  modifiers = {
    {'clump', {count = 500, strength = 0.45, shape = 2}},
    {'noise', {amplitude = 0.025, scale = 2}},
    {'frizz', {amplitude = 0.008}},
    {'taper', {tip = 0.2}},
    {'trim', {amount = 0.12}},
    {'flyaway', {fraction = 0.002, bend = 0.25}},
    {'colour_variation', {amount = 0.12}},
  },
}

-- Long and wavy: the long style a little shorter, in loose waves; the waves are made
-- per strand, then clumps pull each lock onto one strand's wave.
styles.wavy = {
  mask = M.scalp_mask,
  length = function(theta, phi, fx, fy, fz)
    return reach(fx, fy, fz, LONG_END, -0.15)
  end,
  force = styles.long.force,
  volume = 0.3, lift = 0.35, pore_angle = 20,
  modifiers = {
    {'wave', {amplitude = 0.16, frequency = 1.2, phase_jitter = 1}},
    {'clump', {count = 450, strength = 0.7, shape = 0.5}},
    {'frizz', {amplitude = 0.012}},
    {'taper', {tip = 0.2}},
    {'trim', {amount = 0.12}},
    {'flyaway', {fraction = 0.0015, bend = 0.4}},
    {'colour_variation', {amount = 0.12}},
  },
}

-- Curly hair ends above the brows in front and at the jaw at the sides and back.
local CURLY_END = {{0, 7.85}, {30, 7.7}, {55, 6.9}, {90, 6.6}, {180, 6.55}}

-- Curly: shoulder-length ringlets standing off the head; each clump is one strand's
-- curl that its neighbours follow.
styles.curly = {
  mask = M.scalp_mask,
  density = 5500,
  length = function(theta, phi, fx, fy, fz)
    return reach(fx, fy, fz, CURLY_END, 0.1)
  end,
  force = function(theta, phi, fx, fy, fz, x, y, z)
    local f = frame_face(fx, 0, x, y, z, 6.0, 3.0)
    return {f[1] + 1.5 * fx, f[2], f[3]}
  end,
  volume = 0.35, lift = 0.5, pore_angle = 10,
  modifiers = {
    {'curl', {radius = 0.055, frequency = 3.2, root = 0.1, radius_jitter = 0.3, frequency_jitter = 0.15,
              samples = 10}},
    {'clump', {count = 900, strength = 0.75, shape = 0.4}},
    {'frizz', {amplitude = 0.015}},
    {'taper', {tip = 0.3}},
    {'trim', {amount = 0.15}},
    {'colour_variation', {amount = 0.12}},
  },
}

-- A bob: parted on the left, cut at the jaw, a little longer in front; the ends turn
-- under towards the neck.
local BOB_END = {{0, 6.62}, {90, 6.70}, {180, 6.78}}
styles.bob = {
  mask = M.scalp_mask,
  length = function(theta, phi, fx, fy, fz)
    return reach(fx, fy, fz, BOB_END)
  end,
  force = function(theta, phi, fx, fy, fz, x, y, z)
    local f = frame_face(fx, 0.3, x, y, z, 10.0, 1.5)
    -- Below the ears the ends turn under, towards the neck.
    local under = 12.0 * math.max(0, 7.1 - y)
    return {f[1] - under * (x - CENTRE[1]), f[2], f[3] - under * (z - CENTRE[3] - 0.1)}
  end,
  volume = 0.12, lift = 0.3, pore_angle = 20,
  modifiers = {
    {'clump', {count = 700, strength = 0.35, shape = 2}},
    {'noise', {amplitude = 0.02, scale = 3}},
    {'taper', {tip = 0.35}},
    {'trim', {amount = 0.06}},
    {'flyaway', {fraction = 0.002, bend = 0.3}},
    {'colour_variation', {amount = 0.1}},
  },
}

-- A ponytail: the hair is combed back over the scalp to a tie behind the crown, and the
-- tail, a second groom rooted inside the tie, falls from it. The combed hair's force is
-- the direction to the tie along the skull (its part along the skull's radius taken
-- out) plus a little pressure onto the scalp; its length just reaches the tie.
local TIE = {0, 7.76, -0.50}         -- the tie's centre, just off the back of the skull
-- The tie's axis, the way the tail leaves it: down and back, y turned about x by -120°.
local TIE_TURN = -120
M.TIE = TIE
local function to_tie(x, y, z)
  return TIE[1] - x, TIE[2] - y, TIE[3] - z
end
styles.ponytail = {
  mask = M.scalp_mask,
  length = function(theta, phi, fx, fy, fz)
    -- The way over the skull to the tie: the arc between the follicle's and the tie's
    -- directions from the skull's centre, at their mean distance from it.
    local tx, ty, tz = TIE[1] - CENTRE[1], TIE[2] - CENTRE[2], TIE[3] - CENTRE[3]
    local a = math.sqrt(fx * fx + fy * fy + fz * fz)
    local b = math.sqrt(tx * tx + ty * ty + tz * tz)
    local angle = math.acos(clamp((fx * tx + fy * ty + fz * tz) / (a * b), -1, 1))
    return math.max(0.05, angle * (a + b) / 2 - 0.04)
  end,
  force = function(theta, phi, fx, fy, fz, x, y, z)
    local dx, dy, dz = to_tie(x, y, z)
    local rx, ry, rz = x - CENTRE[1], y - CENTRE[2], z - CENTRE[3]
    local r = math.sqrt(rx * rx + ry * ry + rz * rz)
    rx, ry, rz = rx / r, ry / r, rz / r
    local along = dx * rx + dy * ry + dz * rz
    local tx, ty, tz = dx - along * rx, dy - along * ry, dz - along * rz
    local t = math.sqrt(tx * tx + ty * ty + tz * tz) + 1e-9
    return {30 * tx / t - 5 * rx, 30 * ty / t - 5 * ry - 1.0, 30 * tz / t - 5 * rz}
  end,
  lift = 0.1, pore_angle = 30,
  modifiers = {
    {'noise', {amplitude = 0.012, scale = 4}},
    {'frizz', {amplitude = 0.004}},
    {'flyaway', {fraction = 0.001, bend = 0.25}},
    {'colour_variation', {amount = 0.1}},
  },
  -- The tail: a small flat ellipsoid scalp in the tie, facing back; only its half facing
  -- away from the head grows, so the strands leave the tie backwards and fall under
  -- gravity, resting on the head and neck.
  parts = function(options)
    local scale = options.length_scale or 1.0
    local tail = gr.hair('tail', {
      centre = TIE, radii = {0.1, 0.1, 0.03}, segments = 16,
      density = 1.1e6 * (options.density or M.DENSITY) / M.DENSITY,
      length = function(theta, phi, fx, fy, fz) return 1.55 * scale end,
      -- Gravity, and a pull towards the line just behind the tie that holds the tail
      -- together as it falls.
      force = function(theta, phi, fx, fy, fz, x, y, z)
        return {-3.0 * (x - TIE[1]), -10.0, -3.0 * (z - TIE[3] + 0.15)}
      end,
      guides = 300,
      clip = function(theta, phi, fx, fy, fz)
        if fz > -0.004 then return {{{0, -1000, 0}, {0, 1, 0}}} end
        return {}
      end,
      collider = M.HEAD, pore_angle = 0, rigidity = 1.5,
      colour = options.colour or M.colour, alpha = 0.6, radius = 0.004, seed = 6,
      modifiers = {
        {'clump', {count = 50, strength = 0.3, shape = 1.5}},
        {'wave', {amplitude = 0.025, frequency = 1.2}},
        {'frizz', {amplitude = 0.008}},
        {'taper', {tip = 0.2}},
        {'trim', {amount = 0.3}},
        {'flyaway', {fraction = 0.004, bend = 0.5}},
        {'colour_variation', {amount = 0.1}},
      },
    })
    return {tail, M.tie(TIE, TIE_TURN, 0.12)}
  end,
}

-- A short crop: longer on top and brushed up and forward, short at the sides, faded at
-- the nape; stiff, slightly frizzy strands in small clumps.
styles.crop = {
  mask = M.scalp_mask,
  length = function(theta, phi, fx, fy, fz)
    local u = clamp(up(fy), -0.6, 1)
    return 0.04 + 0.3 * clamp((u + 0.1) / 1.0, 0, 1) ^ 2 + 0.06 * clamp(fz, 0, 1)
  end,
  force = {0, -3.0, 1.0}, rigidity = 2.0, pore_angle = 35, segments = 8,
  volume = 0.04, lift = 0.4,
  modifiers = {
    -- Strong clumps (spikes) on top, weaker at the short sides and back, where strong
    -- ones stand up in cones.
    {'clump', {count = 1500, shape = 1,
               strength = function(theta, phi, fx, fy, fz) return 0.2 + 0.5 * clamp(up(fy), 0, 1) end}},
    {'frizz', {amplitude = 0.008, frequency = 12}},
    {'taper', {tip = 0.3}},
    {'trim', {amount = 0.25}},
    {'colour_variation', {amount = 0.1}},
  },
}

-- The ponytail's tie: examples/assets/tie.obj (a torus about y, ring radius 1) scaled to
-- the ring radius `size`, its axis turned about x by `degrees` and placed at `c`, each
-- transform on its own node so that the script's era does not matter.
local tie_mesh
function M.tie(c, degrees, size)
  if not tie_mesh then
    tie_mesh = gr.mesh('tie_mesh', M.TIE_OBJ, {smooth = true})
    tie_mesh:set_material(gr.material({0.08, 0.07, 0.07}, {0.25, 0.25, 0.25}, 30))
  end
  local scaled = gr.node('tie_size')
  scaled:scale(size, size, size)
  scaled:add_child(tie_mesh)
  local turned = gr.node('tie_turn')
  turned:rotate('x', degrees)
  turned:add_child(scaled)
  local tie = gr.node('tie')
  tie:translate(c[1], c[2], c[3])
  tie:add_child(turned)
  return tie
end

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

-- Grows one style's hair. options: length_scale (default 1), colour, density. Returns the
-- hair node and a list of the style's other nodes (empty but for the ponytail's tail and
-- tie).
function M.grow(name, options)
  local s = styles[name]
  if not s then error(('no hairstyle called %q'):format(tostring(name)), 2) end
  options = options or {}
  local scale = options.length_scale or 1.0
  local length = s.length
  local spec = {
    centre = CENTRE, radii = M.RADII, density = options.density or s.density or M.DENSITY,
    segments = s.segments or 16,
    length = type(length) == 'number' and length * scale or function(...) return length(...) * scale end,
    force = s.force, clip = s.clip, rigidity = s.rigidity or 1.0,
    pore_angle = s.pore_angle or 25, colour = options.colour or M.colour, alpha = 0.6, radius = 0.004, seed = 5,
    modifiers = s.modifiers, volume = s.volume, lift = s.lift, guides = s.guides,
  }
  -- A style with a mask grows from the head mesh and rests on it; the others (the seed's
  -- and most user styles) grow from the scalp ellipsoid, which is also their collider.
  if s.mask then
    spec.scalp, spec.mask, spec.collider = M.HEAD, s.mask, 'scalp'
  end
  local hair = gr.hair('hair', spec)
  return hair, s.parts and s.parts(options) or {}
end

-- The head with `hair` (a node or a list of nodes), turned by `turn` degrees about the skull's vertical axis (default
-- M.TURN), then by the arcball's rotation (an axis {x, y, z} and degrees), about the skull's
-- centre. Each transform sits on its own node, so the script's era does not matter.
-- Returns the scene's root and the arcball's node: an interactive script turns the scene by
-- `ball:reset_transform(); ball:rotate(axis, degrees)` on that node, without new nodes.
function M.scene(hair, turn, axis, degrees)
  local root = gr.node('face')
  root:add_child(M.head())
  -- `hair` is one node or a list of them (a style's hair and its parts).
  if type(hair) == 'table' then
    for _, node in ipairs(hair) do root:add_child(node) end
  else
    root:add_child(hair)
  end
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
