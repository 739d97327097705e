-- grsh example: instancing. One column (a box shaft and a sphere cap) is built once and
-- placed twelve times around a circle by adding it as a child of twelve nodes: the scene
-- graph is a DAG, and the renderer instances the shared geometry.

local stone = gr.material({0.75, 0.72, 0.68}, {0.2, 0.2, 0.2}, 10)
local grass = gr.material({0.25, 0.55, 0.25}, {0.0, 0.0, 0.0}, 0)
local brass = gr.material({0.8, 0.6, 0.25}, {0.8, 0.8, 0.5}, 60)

local column = gr.node('column')
local shaft = gr.cube('shaft')
shaft:translate(-0.5, 0, -0.5)
shaft:scale(0.5, 4, 0.5)
shaft:set_material(stone)
column:add_child(shaft)
local cap = gr.sphere('cap')
cap:scale(0.45, 0.45, 0.45)
cap:translate(0, 4.2, 0)
cap:set_material(brass)
column:add_child(cap)

local scene = gr.node('scene')
local ground = gr.mesh('ground', '../assets/octahedron.obj')
ground:scale(14, 0.01, 14)
ground:set_material(grass)
scene:add_child(ground)

for i = 1, 12 do
  local place = gr.node('place' .. i)
  place:translate(5, 0, 0)
  place:rotate('y', i * 30)
  place:add_child(column)
  scene:add_child(place)
end

local centre = gr.sphere('centre')
centre:scale(1.2, 1.2, 1.2)
centre:translate(0, 1.2, 0)
centre:set_material(brass)
scene:add_child(centre)

gr.render(scene, 'colonnade.png', 512, 384,
          {0, 7, 14}, {0, -0.45, -1}, {0, 1, 0}, 50,
          {0.3, 0.3, 0.3},
          {gr.light({10, 20, 15}, {0.85, 0.85, 0.8}, {1, 0, 0}),
           gr.light({-12, 8, -4}, {0.25, 0.25, 0.4}, {1, 0, 0})})
