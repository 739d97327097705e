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
-- Colour… and Length… recolour and regrow it. With no display (or --headless) the script renders each style instead.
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

local function show_preview(density)
  win:show(frame('preview', density or 1))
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
    win:status(('%s: %d strands, %d segments, grown in %.2f s — drag to turn the head')
               :format(what, strands, segments, seconds))
    show_preview(1)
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
    win:colour_dialog{title = 'Hair colour', colour = state.colour, on_change = function(r, g, b)
      state.colour = {r, g, b}
      if state.hair then
        for _, node in ipairs(state.hair) do
          if node:name() ~= 'tie' then node:set_colour(state.colour) end
        end
        show_preview(1)
      end
    end}
  end},
  {'Length…', function()
    win:slider_dialog{title = 'Hair length', sliders = {{'length', 0.3, 2.0, state.length_scale}},
                      on_change = function(v)
                        state.length_scale = v.length
                        regrow(('%s at %.2f× length'):format(state.style, v.length))
                      end}
  end},
})

win:button('Hair Lighting', function()
  win:status('hair lighting…')
  win:show(frame('hair'))
end)
win:button('Ray Trace', function()
  win:status('ray tracing…')
  win:show(frame('raytrace'))
end)

-- The physically based picture: the path tracer refines it pass by pass on screen
-- (1, 2, 4, ... samples per pixel up to 64) until it is done or Cancel stops it.
win:button('Path Trace', function()
  win:status('path tracing…')
  win:show(frame('raytrace', nil, {renderer = 'path', samples = 64, max_depth = 8}))
end)

win:on_drag(function(dx, dy, x, y, w, h)
  ball:drag(x - dx, y - dy, x, y, w, h)
  show_preview(face.INTERACTIVE_DENSITY)
end)
win:on_drag_end(function() show_preview(1) end)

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
