-- GRSH_UI_FPS=1 grsh-ui-demo lua/ui/examples/fps.lua [SIZE]: frame time of the window.
-- A drag over the scene swaps between two SIZE² images, so every drag frame uploads a texture.
local s = tonumber(arg[1] or '512')
local a = ui.image(s, s, function(x, y) return x / s, y / s, 0.5 end)
local b = ui.image(s, s, function(x, y) return y / s, x / s, 0.2 end)
local win = ui.window{ title = 'grsh-ui fps', width = 800, height = 600 }
local flip = false
win:menu('File', { {'Quit', function() win:quit() end} })
win:button('Hair Lighting', function() end)
win:button('Ray Trace', function() end)
win:on_drag(function() flip = not flip; win:show(flip and a or b) end)
win:status('drag to swap images')
win:show(a)
win:run()
