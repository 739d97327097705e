-- face.lua: the seed's face demo — the CC0 head with hair you can turn, restyle, recolour
-- and render, with its whole UI written here on grsh's `ui` module.
--
--   grsh examples/face.lua                    opens the window (needs a display)
--   grsh examples/face.lua --headless         renders every style to face-<style>.png
--   grsh examples/face.lua --fps              prints frames per second while you drag
--   grsh examples/face.lua --styles FILE.lua  adds the styles FILE.lua defines (see below)
--
-- The window: drag with the left mouse button over the head to turn it (an arcball; hair
-- is drawn unlit at an eighth of its density while you drag), **Hair Lighting** renders the
-- hair with the hair lighting model and its shadows over the rasterised head, **Ray Trace**
-- ray-traces the head and composites the lit hair, **Path Trace** renders the physically
-- based picture (Chiang hair BSDF), refining on screen; all run off the UI thread, with
-- progress and a Cancel button in the status line. File → Save image… writes what the
-- window shows; Style picks a hairstyle; Parameters → Colour… recolours the hair (its
-- strands and its fibre material, which Hair Lighting and Path Trace shade with) and
-- Length… regrows it at a multiple of the style's length. Recolouring and regrowing
-- re-render in the mode the window was in (a drag goes back to the preview). With no
-- display (or --headless) the script renders each style instead.
--
-- A styles file is a Lua chunk given the style table and the list of names:
--   local styles, names = ...
--   styles.spiky = { length = function(theta, phi, fx, fy, fz) return 0.5 end,
--                    force = function(...) return {0, 4, 0} end,
--                    clip = function(...) return {} end }
--   table.insert(names, 'spiky')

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
    elseif a == '--styles' then
      i = i + 1
      local file = arg[i] or error('face.lua: --styles needs a file name', 0)
      local chunk = assert(loadfile(file))
      chunk(face.styles, face.style_names)
    else
      error(('face.lua: unknown option %q (use --headless, --fps or --styles FILE)'):format(a), 0)
    end
    i = i + 1
  end
end

-- The head must be there before anything else happens.
face.head()

local function render_style(name, file)
  local root = face.scene(face.grow(name))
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
  mode = 'preview',  -- what the window shows: a key of `modes` below
  hair = nil,     -- the grown hair node
  root = nil,     -- the scene below the camera
  turn = nil,     -- the arcball's node in it
}

-- The hair's colour, as the picker sets it: the strands' own colour (what the preview and
-- the seed's lighting draw) and a fibre material of that colour (what the path tracer and
-- the GPU fibre shader shade with), so every mode shows the colour picked.
local function colour_hair(hair)
  hair:set_colour(state.colour)
  hair:set_material(gr.hair_material{colour = state.colour})
end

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

-- The modes a button starts: the status line's words and the frame. The preview is the
-- mode a drag leaves the window in.
local modes = {
  hair = {label = 'hair lighting', frame = function() return frame('hair') end},
  raytrace = {label = 'ray tracing', frame = function() return frame('raytrace') end},
  path = {label = 'path tracing', frame = function()
    return frame('raytrace', nil, {renderer = 'path', samples = 64, max_depth = 8})
  end},
}

-- What the picture shows, for the status line once a render is done, so that a status
-- never describes an older picture than the one on screen.
local function describe()
  local c = state.colour
  return ('%s, colour #%02x%02x%02x, %.2f× length'):format(state.style,
    math.floor(c[1] * 255 + 0.5), math.floor(c[2] * 255 + 0.5), math.floor(c[3] * 255 + 0.5),
    state.length_scale)
end

-- Renders the current hair in the mode the user chose last: the full-density preview, or
-- the button's render with its progress in the status line and, once done, the time and
-- what it shows. `note` (what just changed) leads the status line while it renders.
local function show_mode(note)
  local m = modes[state.mode]
  if not m then
    show_preview(1)
    return
  end
  win:status(note and ('%s — %s…'):format(note, m.label) or ('%s: %s…'):format(m.label, describe()))
  win:show(m.frame(), function() win:status(('%s — %s'):format(win:status(), describe())) end)
end

-- Grows the current style at the current length and colour; on failure keeps the old hair
-- and says why in the status line.
local function regrow(what)
  win:status(('growing %s…'):format(what))
  -- Let the status line reach the screen before the (fraction of a second) growth.
  win:later(function()
    local ok, hair = pcall(face.grow, state.style,
                           {length_scale = state.length_scale, colour = state.colour})
    if not ok then
      -- The message's first line names the function, the follicle and the cause.
      win:status(('style %s failed: %s'):format(state.style, tostring(hair):match('[^\n]*')))
      state.style = state.shown_style
      return
    end
    colour_hair(hair)
    state.hair = hair
    state.shown_style = state.style
    state.root, state.turn = face.scene(hair)
    local st = hair:stats()
    local grown = ('%s: %d strands, %d segments, grown in %.2f s'):format(what, st.strands, st.segments, st.seconds)
    if modes[state.mode] then
      show_mode(grown)
    else
      win:status(grown .. ' — drag to turn the head')
      show_preview(1)
    end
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
        colour_hair(state.hair)
        show_mode()
      end
    end}
  end},
  {'Length…', function()
    -- The slider multiplies each style's own lengths; it is not a length in scene units.
    win:slider_dialog{title = 'Hair length multiplier',
                      sliders = {{'× style length', 0.3, 2.0, state.length_scale}},
                      on_change = function(v)
                        state.length_scale = v['× style length']
                        regrow(('%s at %.2f× length'):format(state.style, v.length))
                      end}
  end},
})

local function button(label, mode)
  win:button(label, function()
    state.mode = mode
    show_mode()
  end)
end
button('Hair Lighting', 'hair')
button('Ray Trace', 'raytrace')
-- The physically based picture: the path tracer refines it pass by pass on screen
-- (1, 2, 4, ... samples per pixel up to 64) until it is done or Cancel stops it.
button('Path Trace', 'path')

win:on_drag(function(dx, dy, x, y, w, h)
  ball:drag(x - dx, y - dy, x, y, w, h)
  show_preview(face.INTERACTIVE_DENSITY)
end)
-- A drag turns the head in the preview and leaves the window there: re-rendering a slow
-- mode after every turn would make turning to look at the hair slow.
win:on_drag_end(function()
  state.mode = 'preview'
  show_preview(1)
end)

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
