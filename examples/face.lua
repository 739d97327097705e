-- face.lua: the seed's face demo — the CC0 head with hair you can turn, restyle, recolour
-- and render, with its whole UI written here on grsh's `ui` module.
--
--   grsh examples/face.lua                    opens the window (needs a display)
--   grsh examples/face.lua --headless         renders every style to face-<style>.png
--   grsh examples/face.lua --fps              prints frames per second while you drag
--   grsh examples/face.lua --styles FILE.lua  adds the styles FILE.lua defines (see below)
--   grsh examples/face.lua --seed-styles      adds the seed's five styles (seed_long, ...)
--
-- The window: drag with the left mouse button over the head to turn it (an arcball; hair
-- is drawn unlit at an eighth of its density while you drag), **Hair Lighting** renders the
-- hair with the hair lighting model and its shadows over the rasterised head, **Ray Trace**
-- ray-traces the head and composites the lit hair, **Path Trace** renders the physically
-- based picture (Chiang hair BSDF), refining on screen; all run off the UI thread, with
-- progress and a Cancel button in the status line. File → Save image… writes what the
-- window shows; Style picks a hairstyle (long, wavy, curly, bob, ponytail, crop, grown
-- from the head mesh with the groom modifiers: examples/lib/face_scene.lua); Parameters →
-- Colour… recolours it (the strands and the hair's fibre material, so every mode shows the
-- colour picked) and Length… regrows it at a multiple of the style's own length.
--
-- The window remembers the mode the user chose (the preview, Hair Lighting, Ray Trace or
-- Path Trace): a new style, length or colour is rendered again in that mode, with the status
-- line saying what it is rendering and, once it is on screen, what it shows. While the user
-- drags the colour picker the flat preview follows the colour (a slow render per step would
-- only be cancelled by the next); the mode's render starts once, when the user lets go.
-- Dragging the head turns it in the preview and, when the drag ends, renders the mode again.
-- With no display (or --headless) the script renders each style instead.
--
-- A styles file is a Lua chunk given the style table and the list of names:
--   local styles, names = ...
--   styles.spiky = { length = function(theta, phi, fx, fy, fz) return 0.5 end,
--                    force = function(...) return {0, 4, 0} end,
--                    clip = function(...) return {} end }
--   table.insert(names, 'spiky')
-- A style with these three functions grows on the scalp ellipsoid, as the seed's did;
-- one with a `mask` grows from the head mesh (see face_scene.lua for the keys).

local here = (arg and arg[0] or 'face.lua'):match('(.*/)') or './'
package.path = here .. 'lib/?.lua;' .. package.path
local face = require('face_scene')

local options = {headless = false, fps = false}
do
  local i = 1
  while arg and arg[i] do
    local a = arg[i]
    if a == '--headless' then options.headless = true
    elseif a == '--fps' then options.fps = true
    elseif a == '--seed-styles' then
      for _, name in ipairs(face.seed_style_names) do table.insert(face.style_names, name) end
    elseif a == '--styles' then
      i = i + 1
      local file = arg[i] or error('face.lua: --styles needs a file name', 0)
      local chunk = assert(loadfile(file))
      chunk(face.styles, face.style_names)
    else
      error(('face.lua: unknown option %q (use --headless, --fps, --seed-styles or --styles FILE)'):format(a), 0)
    end
    i = i + 1
  end
end

-- The head must be there before anything else happens.
face.head()

-- A style's nodes: its hair and its other parts (the ponytail's tail and tie).
local function grow_all(name, options)
  local hair, parts = face.grow(name, options)
  return {hair, table.unpack(parts)}
end

local function render_style(name, file)
  local root = face.scene(grow_all(name))
  gr.render(root, file, 400, 400, face.EYE, face.VIEW, face.UP, face.FOV, face.AMBIENT, face.lights())
end

local function headless()
  for _, name in ipairs(face.style_names) do
    render_style(name, 'face-' .. name .. '.png')
  end
end

if options.headless or ui == nil or not ui.has_display() then
  headless()
  return
end

-- The interactive demo ------------------------------------------------------------------

local win = ui.window{title = 'grsh face demo', width = 760, height = 640, fps = options.fps}
local ball = ui.arcball{view = face.VIEW, up = face.UP}
local lights = face.lights()

local state = {
  style = face.style_names[1],
  colour = {face.colour[1], face.colour[2], face.colour[3]},
  length_scale = 1.0,
  mode = 'preview',  -- the mode the user chose last: a key of `modes` below
  hair = nil,     -- the grown style's nodes: its hair, then its other parts
  root = nil,     -- the scene below the camera
  turn = nil,     -- the arcball's node in it
}

-- `extra` adds frame options (a renderer and its settings) to the mode's.
local function frame(mode, density, extra)
  state.turn:reset_transform()
  local axis, degrees = ball:rotation()
  if degrees ~= 0 then state.turn:rotate(axis, degrees) end
  local options = {mode = mode, density = density}
  for k, v in pairs(extra or {}) do options[k] = v end
  return gr.frame(state.root, face.EYE, face.VIEW, face.UP, face.FOV, face.AMBIENT, lights, options)
end

-- Every picture the script asks for goes through here, numbered, so that a callback of an
-- older request (one finishing just as a newer was asked for) leaves the status line alone.
local shows = 0
local function show(f, on_done)
  shows = shows + 1
  local n = shows
  win:show(f, on_done and function(image) if n == shows then on_done(image) end end)
end

local function show_preview(density)
  show(frame('preview', density or 1))
end

-- The modes the buttons choose: the status line's words and the frame. The preview is the
-- flat, fast one the window starts in.
local modes = {
  preview = {label = 'preview'},
  hair = {label = 'hair lighting', frame = function() return frame('hair') end},
  raytrace = {label = 'ray tracing', frame = function() return frame('raytrace') end},
  -- The physically based picture: the path tracer refines it pass by pass on screen
  -- (1, 2, 4, ... samples per pixel up to 64) until it is done or Cancel stops it.
  path = {label = 'path tracing', frame = function()
    return frame('raytrace', nil, {renderer = 'path', samples = 64, max_depth = 8})
  end},
}

local function hex(c)
  local function byte(x) return math.floor(math.max(0, math.min(1, x)) * 255 + 0.5) end
  return ('#%02x%02x%02x'):format(byte(c[1]), byte(c[2]), byte(c[3]))
end

-- What the hair on screen is, for the status line once a render is done: the status then
-- describes the picture shown, never an older one.
local function describe()
  return ('%s, colour %s, %.2f× length'):format(state.shown_style or state.style, hex(state.colour), state.length_scale)
end

-- Renders the current hair in the mode the user chose. `note` (what just changed) leads the
-- status line. The preview is shown at once; another mode's status says it is rendering
-- and, when its picture is on screen, the window's "<mode> done in N s" followed by what the
-- picture shows. A newer show() replaces this one: the render thread cancels a running
-- lit or ray-traced frame for any newer request, so renders never queue up.
local function show_mode(note)
  local m = modes[state.mode]
  if not m.frame then
    win:status(('%s — drag to turn the head'):format(note or describe()))
    show_preview(1)
    return
  end
  win:status(('%s — %s…'):format(note or describe(), m.label))
  show(m.frame(), function() win:status(('%s — %s'):format(win:status(), describe())) end)
end

-- The hair's fibre material (what the path tracer shades with, and what a fibre shader
-- reads) and, for a picked colour, the strands' own colour (what the preview and the hair
-- lighting draw), so every mode shows the colour picked. Freshly grown hair keeps the
-- per-strand colour variation its style gave it: its material takes the strands' colour.
local function colour_hair(nodes, picked)
  local material = gr.hair_material{colour = picked or 'strand'}
  for _, node in ipairs(nodes) do
    if node:name() ~= 'tie' then
      if picked then node:set_colour(picked) end
      node:set_material(material)
    end
  end
end

-- Grows the current style at the current length and colour; on failure keeps the old hair
-- and says why in the status line.
local function regrow(what)
  win:status(('growing %s…'):format(what))
  -- Let the status line reach the screen before the (fraction of a second) growth.
  win:later(function()
    local ok, nodes = pcall(grow_all, state.style, {length_scale = state.length_scale, colour = state.colour})
    if not ok then
      -- The message's first line names the function, the follicle and the cause.
      win:status(('style %s failed: %s'):format(state.style, tostring(nodes):match('[^\n]*')))
      state.style = state.shown_style
      return
    end
    colour_hair(nodes)
    state.hair = nodes
    state.shown_style = state.style
    state.root, state.turn = face.scene(nodes)
    -- Strands and times (growth and modifiers) summed over the style's hair nodes (the
    -- tie is a mesh).
    local strands, segments, seconds = 0, 0, 0
    for _, node in ipairs(nodes) do
      if node:name() ~= 'tie' then
        local st = node:stats()
        strands, segments = strands + st.strands, segments + st.segments
        seconds = seconds + st.seconds + st.modifier_seconds
      end
    end
    show_mode(('%s: %d strands, %d segments, grown in %.2f s'):format(what, strands, segments, seconds))
  end)
end

win:menu('File', {
  {'Save image…', function()
    win:prompt{title = 'Save image', label = 'File', text = 'face.png', button = 'Save',
               on_ok = function(path)
                 win:save(path)
                 win:status('saved ' .. path)
               end}
  end},
  {'Quit', function() win:quit() end},
})

local style_items = {}
for _, name in ipairs(face.style_names) do
  table.insert(style_items, {name, function()
    state.style = name
    regrow(name)
  end})
end
win:menu('Style', style_items)

win:menu('Parameters', {
  {'Colour…', function()
    win:colour_dialog{title = 'Hair colour', colour = state.colour,
      -- Every step of a drag over the picker: recolour and show the fast preview.
      on_change = function(r, g, b)
        state.colour = {r, g, b}
        if not state.hair then return end
        colour_hair(state.hair, state.colour)
        show_preview(1)
        if modes[state.mode].frame then
          win:status(('colour %s — preview; %s when you let go'):format(hex(state.colour), modes[state.mode].label))
        else
          win:status(('colour %s — drag to turn the head'):format(hex(state.colour)))
        end
      end,
      -- The colour settled (the user let go of the picker): render the mode once.
      on_release = function()
        if state.hair and modes[state.mode].frame then show_mode('colour ' .. hex(state.colour)) end
      end}
  end},
  {'Length…', function()
    -- The slider multiplies each style's own lengths; it is not a length in scene units.
    win:slider_dialog{title = 'Hair length multiplier',
                      sliders = {{'× style length', 0.3, 2.0, state.length_scale}},
                      on_change = function(v)
                        state.length_scale = v['× style length']
                        regrow(('%s at %.2f× length'):format(state.style, state.length_scale))
                      end}
  end},
})

-- Each button chooses its mode (kept for the next recolour, regrowth or drag) and renders it.
for _, b in ipairs{{'Hair Lighting', 'hair'}, {'Ray Trace', 'raytrace'}, {'Path Trace', 'path'}} do
  win:button(b[1], function()
    state.mode = b[2]
    show_mode()
  end)
end

win:on_drag(function(dx, dy, x, y, w, h)
  ball:drag(x - dx, y - dy, x, y, w, h)
  show_preview(face.INTERACTIVE_DENSITY)
  if modes[state.mode].frame then
    win:status(('turning the head — %s when you let go'):format(modes[state.mode].label))
  end
end)
-- The drag turned the head in the preview; back to the mode the user was in.
win:on_drag_end(function() show_mode() end)

regrow(state.style)
-- DISPLAY may name a server that is not there (an ssh session without X forwarding):
-- that is no display either, so render the styles instead of failing.
local ok, err = pcall(win.run, win)
if not ok then
  if tostring(err):find('cannot open a display', 1, true) then
    io.stderr:write(('face.lua: %s; rendering every style to face-<style>.png instead\n')
                    :format(tostring(err):match('[^\n]*')))
    headless()
  else
    error(err, 0)
  end
end
