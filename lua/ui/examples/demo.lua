-- grsh-ui-demo lua/ui/examples/demo.lua [MARKER_FILE]
-- A window with a menu, two buttons, a colour and a slider dialog, and a rendered gradient.
local marker = arg[1]
local win = ui.window{ title = 'grsh-ui demo', width = 640, height = 480 }
local colour = {0.9, 0.5, 0.2}
local scale = 1.0
local angle = 0

local function render(w, h)
  -- small on purpose: ui.image calls Lua per pixel
  local s = 96
  return ui.image(s, s, function(x, y)
    local u, v = x / s - 0.5, y / s - 0.5
    local a = math.atan(v, u) + angle
    local r = math.sqrt(u * u + v * v) * 2 / scale
    local k = (r < 1) and (0.5 + 0.5 * math.cos(a * 3)) or 0.05
    return colour[1] * k, colour[2] * k, colour[3] * k
  end)
end

win:menu('File', {
  {'Save image…', function() win:save('demo.png'); win:status('saved demo.png') end},
  {'Quit', function() win:quit() end},
})
win:menu('Parameters', {
  {'Colour…', function()
    win:colour_dialog{ title = 'Colour', colour = colour, on_change = function(r, g, b)
      colour = {r, g, b}; win:show(render)  -- re-render
      win:status(string.format('colour %.2f %.2f %.2f', r, g, b))
    end }
  end},
  {'Length…', function()
    win:slider_dialog{ title = 'Length', sliders = { {'scale', 0.2, 2, scale} }, on_change = function(v)
      scale = v.scale; win:show(render); win:status(string.format('scale %.2f', scale))
    end }
  end},
})
win:button('Press me', function()
  if marker then local f = assert(io.open(marker, 'w')); f:write('pressed\n'); f:close() end
  colour = {1, 0, 0}
  win:show(render)
  win:status('pressed')
end)
win:button('Error', function() error('this button always fails') end)
win:on_drag(function(dx, dy) angle = angle + dx * 0.01; win:show(render) end)
win:status('ready')
win:show(render)
win:run()
print('bye')
