-- face_styles.lua: the face demo's styles side by side in one picture, as the README
-- shows them (docs/images/styles-path.png and styles-hair.png).
--
--   grsh examples/face_styles.lua                       path-traced, styles-path.png
--   grsh examples/face_styles.lua --hair-lighting       Hair Lighting, styles-hair.png
--   grsh examples/face_styles.lua --size 480 --spp 16   a quicker picture
--   grsh examples/face_styles.lua --seed                the seed's styles instead
--
-- Every head stands in the same scene, on a grid, seen from far away through a narrow
-- field of view, so each looks as it does in the demo's window and one render makes the
-- whole picture.

local here = (arg and arg[0] or 'face_styles.lua'):match('(.*/)') or './'
package.path = here .. 'lib/?.lua;' .. package.path
local face = require('face_scene')

local options = {path = true, size = 360, spp = 64, seed = false, out = nil}
do
  local i = 1
  while arg and arg[i] do
    local a = arg[i]
    if a == '--hair-lighting' then options.path = false
    elseif a == '--seed' then options.seed = true
    elseif a == '--size' then i = i + 1; options.size = tonumber(arg[i]) or error('--size needs a number', 0)
    elseif a == '--spp' then i = i + 1; options.spp = tonumber(arg[i]) or error('--spp needs a number', 0)
    elseif a == '--out' then i = i + 1; options.out = arg[i] or error('--out needs a file name', 0)
    else
      error(('face_styles.lua: unknown option %q (use --hair-lighting, --seed, --size N, --spp N or --out FILE)')
            :format(a), 0)
    end
    i = i + 1
  end
end

face.head()
local HAIR = gr.hair_material{eumelanin = 1.3, pheomelanin = 0.4}
local names = options.seed and face.seed_style_names or face.style_names
local COLUMNS = 3
local ROWS = math.ceil(#names / COLUMNS)
-- One cell per head, in the head mesh's units: wide enough for curly hair, tall enough
-- for the long styles below the neck.
local DX, DY = 2.9, 3.6
local LOOK = {0, 7.1, 0}   -- where the demo's camera looks, on each head
local TURNS = {ponytail = 115, seed_ponytail = 115}
local root = gr.node('styles')
for i, name in ipairs(names) do
  local hair, parts = face.grow(name)
  -- Dark brown fibres (the melanins of the README's other path-traced hair); Hair
  -- Lighting keeps the strands' own colour.
  if options.path then
    for _, node in ipairs({hair, table.unpack(parts)}) do
      if node:name() ~= 'tie' then node:set_material(HAIR) end
    end
  end
  local cell = gr.node('cell_' .. name)
  local col, row = (i - 1) % COLUMNS, (i - 1) // COLUMNS
  cell:translate((col - (COLUMNS - 1) / 2) * DX, ((ROWS - 1) / 2 - row) * DY, 0)
  -- The ponytail is seen more from behind, to show its tie and tail.
  cell:add_child((face.scene({hair, table.unpack(parts)}, TURNS[name])))
  root:add_child(cell)
  local st = hair:stats()
  io.stderr:write(('%s: %d strands grown in %.2f s\n'):format(name, st.strands, st.seconds))
end

-- The demo's camera moved back along its own line of sight, so that the grid fills the
-- picture with each head seen from the same direction as in the window.
local distance = 45
local v = face.VIEW
local vl = math.sqrt(v[1] ^ 2 + v[2] ^ 2 + v[3] ^ 2)
local eye = {LOOK[1] - v[1] / vl * distance, LOOK[2] - v[2] / vl * distance, LOOK[3] - v[3] / vl * distance}
local height = ROWS * DY
local fov = 2 * math.deg(math.atan(height / 2 / distance))
-- The demo's lights in the same directions, six times as far, so every head is lit alike.
local lights = {}
for _, l in ipairs({{{4, 11, 9}, {0.9, 0.88, 0.85}}, {{-7, 6, -3}, {0.3, 0.3, 0.4}}}) do
  local p = l[1]
  lights[#lights + 1] = gr.light({LOOK[1] + (p[1] - LOOK[1]) * 6, LOOK[2] + (p[2] - LOOK[2]) * 6,
                                  LOOK[3] + (p[3] - LOOK[3]) * 6}, l[2], {1, 0, 0})
end
local w = math.floor(options.size * COLUMNS)
local h = math.floor(w * height / (COLUMNS * DX))
local suffix = options.seed and '-seed' or ''
if options.path then
  gr.render(root, options.out or ('styles-path' .. suffix .. '.png'), w, h, eye, v, face.UP, fov, face.AMBIENT,
            lights, {renderer = 'path', samples = options.spp, max_depth = 8})
else
  local frame = gr.frame(root, eye, v, face.UP, fov, face.AMBIENT, lights, {mode = 'hair'})
  frame:render(w, h):save(options.out or ('styles-hair' .. suffix .. '.png'))
end
