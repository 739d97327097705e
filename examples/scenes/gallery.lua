-- grsh example: spheres, boxes and a mesh on a floor, lit by two lights.
-- Run: grsh examples/scenes/gallery.lua   (writes gallery.png in the working directory)

local red    = gr.material({0.8, 0.2, 0.2}, {0.6, 0.6, 0.6}, 40)
local gold   = gr.material({0.9, 0.7, 0.3}, {0.7, 0.6, 0.4}, 25)
local teal   = gr.material({0.2, 0.6, 0.6}, {0.3, 0.3, 0.3}, 10)
local floor  = gr.material({0.6, 0.6, 0.55}, {0.0, 0.0, 0.0}, 0)

local root = gr.node('root')

local ground = gr.cube('ground')
ground:scale(20, 0.2, 20)
ground:translate(-10, -1.2, -10)
ground:set_material(floor)
root:add_child(ground)

local ball = gr.sphere('ball')
ball:set_material(red)
root:add_child(ball)

-- An ellipsoid: a unit sphere under a non-uniform scale.
local egg = gr.sphere('egg')
egg:scale(0.6, 1.0, 0.6)
egg:translate(2.2, 0, -0.5)
egg:set_material(gold)
root:add_child(egg)

local block = gr.nh_box('block', {-3.2, -1, -1}, 1.4)
block:set_material(teal)
root:add_child(block)

local gem = gr.mesh('gem', '../assets/octahedron.obj')
gem:scale(0.7, 1.1, 0.7)
gem:rotate('y', 30)
gem:translate(-0.5, 0.2, 2.0)
gem:set_material(gold)
root:add_child(gem)

local key  = gr.light({6, 10, 8}, {0.9, 0.9, 0.85}, {1, 0, 0})
local fill = gr.light({-8, 4, 6}, {0.3, 0.3, 0.45}, {1, 0, 0})

gr.render(root, 'gallery.png', 512, 384,
          {0, 2.5, 9}, {0, -0.25, -1}, {0, 1, 0}, 45,
          {0.25, 0.25, 0.25}, {key, fill})
