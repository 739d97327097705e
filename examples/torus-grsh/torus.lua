-- A torus from the third-party plugin, ray traced exactly (no tessellation), beside a
-- sphere for scale. Run with the shell that registers the plugin:
--   cargo run --release -p grsh-torus-shell -- examples/torus-grsh/torus.lua

local copper = gr.material({0.85, 0.45, 0.25}, {0.8, 0.7, 0.6}, 60)
local blue   = gr.material({0.3, 0.4, 0.9}, {0.5, 0.5, 0.5}, 30)
local floor  = gr.material({0.7, 0.7, 0.7}, {0, 0, 0}, 0)

local root = gr.node('root')

local ring = gr.torus('ring', {major_radius = 1.2, minor_radius = 0.35})
ring:rotate('x', 60)
ring:translate(0, 0.3, 0)
ring:set_material(copper)
root:add_child(ring)

local ball = gr.nh_sphere('ball', {0, 0.3, 0}, 0.45)
ball:set_material(blue)
root:add_child(ball)

local ground = gr.cube('ground')
ground:translate(-0.5, -1, -0.5)
ground:scale(10, 0.1, 10)
ground:translate(0, -1.2, 0)
ground:set_material(floor)
root:add_child(ground)

gr.render(root, 'torus.png', 320, 240,
          {0, 1.5, 5}, {0, -0.3, -1}, {0, 1, 0}, 45,
          {0.25, 0.25, 0.25},
          {gr.light({4, 6, 5}, {0.9, 0.9, 0.9}, {1, 0, 0})})
